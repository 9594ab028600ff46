//! The layout the viewer opens on: schematic and wedging events on the
//! left; contact states, tooth forces and bearing loads stacked on the
//! right so a wedging interval lines up with the force and bearing peaks.

use super::paths::{self, SIM_TIME};
use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView, StateTimelineView, Tabs,
    TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

/// `exaggeration`: the schematic's displacement scale, named in its title.
pub fn blueprint(planets: usize, exaggeration: f64) -> Blueprint {
    let schematic = Spatial2DView::new(format!(
        "Schematic: carrier frame, mm, displacements x{:.0}",
        exaggeration
    ))
    .with_origin(paths::SCHEMATIC);
    let left = Vertical::new([
        schematic.into(),
        Tabs::new([
            TextLogView::new("Wedging events").with_origin(paths::EVENTS).into(),
            TextDocumentView::new("Legend").with_origin(paths::LEGEND).into(),
        ])
        .into(),
    ])
    .with_row_shares([3.0, 1.0]);
    let mut forces: Vec<ContainerLike> = vec![TimeSeriesView::new("Tooth forces (N), all meshes")
        .with_origin("tooth_force")
        .into()];
    for j in 1..=planets {
        forces.push(
            TimeSeriesView::new(format!("Planet {j}: tooth forces and bearing load (N)"))
                .with_contents([
                    format!("tooth_force/planet_{j}/**"),
                    paths::planet_bearing(j, "magnitude"),
                ])
                .into(),
        );
    }
    // Entity filters have no mid-path wildcard: list the magnitudes.
    let bearings: Vec<String> = (1..=planets)
        .map(|j| paths::planet_bearing(j, "magnitude"))
        .chain([paths::CARRIER_RING_BEARING.into(), paths::SUN_RING_BEARING.into()])
        .collect();
    let right = Vertical::new([
        StateTimelineView::new("Contact states (red = WEDGED)")
            .with_origin("contact_state")
            .into(),
        Tabs::new(forces).into(),
        TimeSeriesView::new("Bearing loads (N)").with_contents(bearings).into(),
        Tabs::new([
            TimeSeriesView::new("Load sharing factor (1 = equal)")
                .with_origin("load_sharing")
                .into(),
            TimeSeriesView::new("Radial closure (mm)")
                .with_origin("radial_closure")
                .into(),
            TimeSeriesView::new("Vibration, ring (m/s^2)")
                .with_origin("vibration")
                .into(),
            TimeSeriesView::new("Commands: carrier torque (N m), aero load")
                .with_origin("commands")
                .into(),
            TimeSeriesView::new("Carrier angle (deg)").with_origin("carrier").into(),
        ])
        .into(),
    ])
    .with_row_shares([1.5, 1.6, 1.2, 1.0]);
    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([1.0, 1.3]))
        // The views get the room; the panels are one click away.
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_timeline(SIM_TIME)
                .with_state(PanelState::Collapsed),
        )
}
