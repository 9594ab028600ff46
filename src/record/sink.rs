//! Telemetry samples to bag messages: `ros::wire::TickMessages` per
//! recorded tick on `<ns>/tooth_forces`, `<ns>/bearing_loads`,
//! `<ns>/mesh_states`, `<ns>/state`, `<ns>/tooth_contacts`, plus `/clock`; other topics (commands,
//! diagnostics) through [`TelemetryRecorder::add_topic`].

use super::writer::{BagSummary, BagWriter, ChannelId, LossCounter, RecordOptions, RunInfo};
use super::{encode_cdr, Qos, RecordError};
use crate::ros::faults::ToothContactsMsg;
use crate::ros::wire::{BearingLoads, Clock, GearboxState, MeshStates, Message, TickMessages, Time, ToothForces};
use crate::telemetry::Sample;
use std::path::Path;

/// The per-tick topics, relative to the namespace (`/clock` is global).
pub const TELEMETRY_TOPICS: [&str; 6] = [
    "tooth_forces",
    "bearing_loads",
    "mesh_states",
    "state",
    "/clock",
    "tooth_contacts",
];

/// What the sink records.
#[derive(Debug, Clone)]
pub struct SinkOptions {
    /// Topic prefix, e.g. `/gearbox` (empty: topics at the root).
    pub namespace: String,
    /// `header.frame_id` of the telemetry messages.
    pub frame_id: String,
    /// Record every `every_ticks`-th tick (1 = every tick); `/clock` too.
    pub every_ticks: u64,
    /// Topic name patterns (`*` matches anything): empty = every topic.
    pub include: Vec<String>,
    /// Patterns of topics not to record (applied after `include`).
    pub exclude: Vec<String>,
    /// The node's topic remaps, both sides resolved (`ros::names`): the
    /// bag holds the names the node publishes.
    pub remaps: Vec<(String, String)>,
}

impl Default for SinkOptions {
    fn default() -> Self {
        SinkOptions {
            namespace: "/gearbox".into(),
            frame_id: crate::ros::wire::CARRIER_FRAME_ID.into(),
            every_ticks: 1,
            include: vec![],
            exclude: vec![],
            remaps: vec![],
        }
    }
}

impl SinkOptions {
    /// `every_ticks` for recording at `record_rate_hz` with ticks at `tick_rate_hz`.
    pub fn every_ticks_for(tick_rate_hz: f64, record_rate_hz: f64) -> Option<u64> {
        let k = tick_rate_hz / record_rate_hz;
        (record_rate_hz > 0.0 && k >= 1.0 && (k - k.round()).abs() < 1e-9).then(|| k.round() as u64)
    }

    /// Full topic name of a relative one, after the remaps.
    pub fn topic(&self, relative: &str) -> String {
        let full = crate::ros::names::resolve(relative, &self.namespace, "");
        crate::ros::names::remapped(full, &self.remaps)
    }

    pub fn wants(&self, topic: &str) -> bool {
        (self.include.is_empty() || self.include.iter().any(|p| glob(p, topic)))
            && !self.exclude.iter().any(|p| glob(p, topic))
    }
}

/// `*` matches any run of characters; everything else literally.
fn glob(pattern: &str, s: &str) -> bool {
    let Some((head, rest)) = pattern.split_once('*') else {
        return pattern == s;
    };
    let Some(mut s) = s.strip_prefix(head) else {
        return false;
    };
    let parts: Vec<&str> = rest.split('*').collect();
    for (i, p) in parts.iter().enumerate() {
        if i == parts.len() - 1 {
            return s.ends_with(p);
        }
        match s.find(p) {
            Some(at) => s = &s[at + p.len()..],
            None => return false,
        }
    }
    true
}

/// Records telemetry samples (and any other message) into a bag.
pub struct TelemetryRecorder {
    writer: BagWriter,
    opts: SinkOptions,
    msgs: TickMessages,
    clock: Clock,
    buf: Vec<u8>,
    /// Channels of [`TELEMETRY_TOPICS`], `None` where filtered out.
    channels: [Option<ChannelId>; 6],
}

impl TelemetryRecorder {
    /// `dof_names`: `Layout::dof_name` of every coordinate (see [`dof_names`]).
    pub fn create(
        dir: impl AsRef<Path>,
        dof_names: Vec<String>,
        run: RunInfo,
        opts: SinkOptions,
        record: RecordOptions,
    ) -> Result<Self, RecordError> {
        if opts.every_ticks == 0 {
            return Err(RecordError::Options {
                path: dir.as_ref().to_path_buf(),
                message: "every_ticks must be at least 1".into(),
            });
        }
        let mut writer = BagWriter::create(dir, run, record)?;
        let types = [
            ToothForces::TYPE_NAME,
            BearingLoads::TYPE_NAME,
            MeshStates::TYPE_NAME,
            GearboxState::TYPE_NAME,
            Clock::TYPE_NAME,
            ToothContactsMsg::TYPE_NAME,
        ];
        let mut channels = [None; 6];
        for (i, rel) in TELEMETRY_TOPICS.iter().enumerate() {
            let name = opts.topic(rel);
            if opts.wants(&name) {
                let qos = if i == 4 { Qos::CLOCK } else { Qos::DEFAULT };
                channels[i] = Some(writer.add_topic(&name, types[i], qos)?);
            }
        }
        Ok(TelemetryRecorder {
            writer,
            opts,
            msgs: TickMessages::new(dof_names),
            clock: Clock::default(),
            buf: Vec::with_capacity(4096),
            channels,
        })
    }

    /// Records `s` if its tick is one to record; returns whether it did.
    pub fn record(&mut self, s: &Sample) -> Result<bool, RecordError> {
        if !s.tick.is_multiple_of(self.opts.every_ticks) {
            return Ok(false);
        }
        self.msgs.fill(s, &self.opts.frame_id);
        let stamp = Time::from_secs(s.t_secs);
        self.clock.clock = stamp;
        let t_ns = stamp.as_nanos().max(0) as u64;
        let m = &self.msgs;
        let w = &mut self.writer;
        let buf = &mut self.buf;
        put(w, buf, self.channels[0], t_ns, &m.tooth_forces)?;
        put(w, buf, self.channels[1], t_ns, &m.bearing_loads)?;
        put(w, buf, self.channels[2], t_ns, &m.mesh_states)?;
        put(w, buf, self.channels[3], t_ns, &m.state)?;
        put(w, buf, self.channels[4], t_ns, &self.clock)?;
        put(w, buf, self.channels[5], t_ns, &m.tooth_contacts)?;
        Ok(true)
    }

    /// The messages of the last recorded sample.
    pub fn messages(&self) -> &TickMessages {
        &self.msgs
    }

    /// Adds another topic (relative names get the namespace); `None` if
    /// the filters exclude it.
    pub fn add_topic<M: Message>(&mut self, topic: &str, qos: Qos) -> Result<Option<ChannelId>, RecordError> {
        let name = self.opts.topic(topic);
        if !self.opts.wants(&name) {
            return Ok(None);
        }
        self.writer.add_topic(&name, M::TYPE_NAME, qos).map(Some)
    }

    /// Records `msg` on a topic from [`add_topic`](Self::add_topic) at simulation time `time_ns`.
    pub fn write_message<M: Message>(
        &mut self,
        ch: Option<ChannelId>,
        time_ns: u64,
        msg: &M,
    ) -> Result<(), RecordError> {
        put(&mut self.writer, &mut self.buf, ch, time_ns, msg)
    }

    pub fn options(&self) -> &SinkOptions {
        &self.opts
    }

    pub fn writer(&self) -> &BagWriter {
        &self.writer
    }

    pub fn writer_mut(&mut self) -> &mut BagWriter {
        &mut self.writer
    }

    pub fn lost_messages(&self) -> u64 {
        self.writer.lost_messages()
    }

    pub fn loss_counter(&self) -> LossCounter {
        self.writer.loss_counter()
    }

    pub fn finish(self) -> Result<BagSummary, RecordError> {
        self.writer.finish()
    }
}

fn put<M: Message>(
    w: &mut BagWriter,
    buf: &mut Vec<u8>,
    ch: Option<ChannelId>,
    t_ns: u64,
    msg: &M,
) -> Result<(), RecordError> {
    let Some(ch) = ch else { return Ok(()) };
    encode_cdr(msg, buf).map_err(|source| RecordError::Encode {
        topic: M::TYPE_NAME.to_string(),
        source,
    })?;
    w.write(ch, t_ns, buf)
}

/// The coordinate names of `model`, for [`TelemetryRecorder::create`].
pub fn dof_names(model: &crate::model::GearboxModel) -> Vec<String> {
    (0..model.dofs()).map(|i| model.layout().dof_name(i)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs_and_filters() {
        assert!(glob("/gearbox/*", "/gearbox/state"));
        assert!(!glob("/gearbox/*", "/clock"));
        assert!(glob("*state*", "/gearbox/mesh_states"));
        assert!(glob("/clock", "/clock") && !glob("/clock", "/clockx"));
        let o = SinkOptions {
            exclude: vec!["*/state".into()],
            ..Default::default()
        };
        assert!(o.wants("/gearbox/tooth_forces") && !o.wants("/gearbox/state"));
        assert_eq!(o.topic("state"), "/gearbox/state");
        assert_eq!(o.topic("/clock"), "/clock");
        assert_eq!(SinkOptions::every_ticks_for(1000.0, 250.0), Some(4));
        assert_eq!(SinkOptions::every_ticks_for(1000.0, 300.0), None);
    }
}
