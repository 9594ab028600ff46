//! The layout the viewer opens on: schematic and wedging events on the
//! left; contact states, tooth forces and bearing loads stacked on the
//! right so a wedging interval lines up with the force and bearing peaks.
//! The CM ground truth and sensors (issue 12) get a faults panel on the
//! left and a sensors tab on the right, in front when the recording has them.

use super::paths::{self, SIM_TIME};
use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView, StateTimelineView, Tabs,
    TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

/// What a recording holds, known when its layout is sent (a bag's topics,
/// the running configuration): those views come first.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LayoutHints {
    /// Accelerometers or a tacho.
    pub sensors: bool,
    /// A faults topic.
    pub faults: bool,
}

/// `exaggeration`: the schematic's displacement scale, named in its title.
pub fn blueprint(planets: usize, exaggeration: f64, hints: LayoutHints) -> Blueprint {
    let schematic = Spatial2DView::new(format!(
        "Schematic: carrier frame, mm, displacements x{:.0}",
        exaggeration
    ))
    .with_origin(paths::SCHEMATIC);
    let wedging: [ContainerLike; 2] = [
        TextLogView::new("Wedging events").with_origin(paths::EVENTS).into(),
        TextDocumentView::new("Legend").with_origin(paths::LEGEND).into(),
    ];
    let faults: [ContainerLike; 3] = [
        TextDocumentView::new("Faults (ground truth)")
            .with_origin(paths::FAULTS_ACTIVE)
            .into(),
        TextLogView::new("Fault events")
            .with_origin(paths::FAULTS_EVENTS)
            .into(),
        TimeSeriesView::new("Fault severity")
            .with_origin(paths::FAULTS_SEVERITY)
            .into(),
    ];
    let notes: Vec<ContainerLike> = if hints.faults {
        faults.into_iter().chain(wedging).collect()
    } else {
        wedging.into_iter().chain(faults).collect()
    };
    let left = Vertical::new([schematic.into(), Tabs::new(notes).into()]).with_row_shares([3.0, 1.2]);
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
    let faulted: Vec<String> = (1..=planets)
        .flat_map(|j| ["sun", "ring"].map(|g| paths::tooth_contact(j, g, "faulted")))
        .collect();
    let sensors: [ContainerLike; 4] = [
        TimeSeriesView::new("Accelerometers (at their sample times)")
            .with_origin(paths::ACCELEROMETERS)
            .into(),
        TimeSeriesView::new("Tacho: pulses (revolution n) and true carrier angle (deg)")
            .with_origin(paths::TACHO)
            .into(),
        TimeSeriesView::new("Faulted tooth in contact, per mesh (severity, 0 = none)")
            .with_contents(faulted)
            .into(),
        TimeSeriesView::new("Teeth in contact (newest pair, 0-based)")
            .with_origin("tooth_contacts")
            .into(),
    ];
    let mut others: Vec<ContainerLike> = vec![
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
    ];
    let bottom: Vec<ContainerLike> = if hints.sensors {
        sensors.into_iter().chain(others).collect()
    } else {
        others.extend(sensors);
        others
    };
    let right = Vertical::new([
        StateTimelineView::new("Contact states (red = WEDGED)")
            .with_origin("contact_state")
            .into(),
        Tabs::new(forces).into(),
        TimeSeriesView::new("Bearing loads (N)").with_contents(bearings).into(),
        Tabs::new(bottom).into(),
    ])
    .with_row_shares(if hints.sensors {
        [1.2, 1.4, 1.0, 1.7]
    } else {
        [1.5, 1.6, 1.2, 1.0]
    });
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
