//! The recording thread of `simulate` (and `sweep`): the sensor model
//! (replayed from what the simulation recorded of its outputs, see
//! `sensors::feed`), CDR encoding, chunking, compression and writes run on
//! a second core while the simulation steps. Lossless, unlike `run`'s
//! recorder: offline there is no deadline, so a full channel makes the
//! simulation wait instead of dropping. Ticks travel in batches, and their buffers go back to the
//! simulation through a pool, so a tick allocates nothing once the pool
//! is primed.

use crate::model::GearboxModel;
use crate::record::{BagSummary, ChannelId, Qos, RecordError, SensorTopics, TelemetryRecorder};
use crate::ros::faults::FaultState;
use crate::ros::wire::SensorMessages;
use crate::sensors::{SensorFeed, Sensors};
use crate::telemetry::Sample;
use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use std::thread::JoinHandle;
use std::time::Instant;

/// Simulated ticks in flight (1 s; a few MB at 51.2 kHz, recording every tick).
/// The writer keeps up on average but stops at every chunk until the
/// bag's helper process has written it (and, until the helper synced
/// after answering, synced it: about 100 times in issue 12's 30 s run, up
/// to 2.5 ms each under strace). With 64, that case waited 0.17 s of its
/// 0.99 s, with 1024 0.05 s of 0.80 s (medians of 21 pairs), for 3.5 MB more.
const IN_FLIGHT_TICKS: usize = 1024;

/// Simulated ticks handed over at once (at least one recorded tick). One
/// hand-over per tick woke the idle writer every tick: a futex call that
/// took about 8% of the simulation thread.
const BATCH_TICKS: usize = 16;

/// One recorded tick: its telemetry, what the sensors read up to it, and
/// the fault list if it changed since the last one; or (`recorded` false)
/// only a fault change at a tick not recorded.
#[derive(Default)]
struct Tick {
    recorded: bool,
    sample: Sample,
    feed: SensorFeed,
    faults: Option<FaultState>,
}

/// Consecutive ticks for the writer: the first `len` of `ticks` (the rest
/// are buffers kept for reuse).
#[derive(Default)]
struct Batch {
    ticks: Vec<Tick>,
    len: usize,
}

impl Batch {
    /// The next tick's slot, its buffers reused.
    fn push(&mut self) -> &mut Tick {
        if self.len == self.ticks.len() {
            self.ticks.push(Tick::default());
        }
        self.len += 1;
        &mut self.ticks[self.len - 1]
    }
}

/// What the thread leaves: the first write error (which stopped it), and
/// the bag's own result.
type Outcome = (Option<RecordError>, Result<BagSummary, RecordError>);

/// The simulation's end of the recording thread.
pub(super) struct BagThread {
    items: Option<Sender<Batch>>,
    pool: Receiver<Batch>,
    /// The batch being filled.
    pending: Batch,
    handle: JoinHandle<Outcome>,
    every_ticks: u64,
    /// Ticks handed over at once.
    batch_len: usize,
    waited_secs: f64,
}

/// The thread has stopped on a write error (see [`BagThread::finish`]).
#[derive(Debug)]
pub(super) struct Stopped;

impl BagThread {
    /// Starts the thread on `rec`, adding the sensor topics `msgs` has
    /// messages for and the latched faults topic, which starts at `faults`.
    /// `sensors` run there, on what the simulation's feed recorded, with
    /// `model` (the simulation's parameters and output set).
    pub fn spawn(
        mut rec: TelemetryRecorder,
        mut msgs: SensorMessages,
        faults: FaultState,
        (mut sensors, model): (Sensors, GearboxModel),
    ) -> Result<Self, RecordError> {
        let topics = SensorTopics::add(&mut rec, &msgs)?;
        let ch = rec.add_topic::<FaultState>("faults", Qos::LATCHED)?;
        rec.write_message(ch, 0, &faults)?;
        let every_ticks = rec.options().every_ticks;
        let dir = rec.writer().dir().to_path_buf();
        // Counted in simulated ticks, not recorded ones: a recorded tick
        // carries the sensors' samples since the last (1 s of them at
        // `--record-rate-hz 1`, where 1024 in flight would hold gigabytes).
        let batch_len = (BATCH_TICKS as u64 / every_ticks).max(1) as usize;
        let in_flight = (IN_FLIGHT_TICKS as u64 / (every_ticks * batch_len as u64)).max(2) as usize;
        let (tx, rx) = bounded::<Batch>(in_flight);
        let (pool_tx, pool) = bounded::<Batch>(in_flight + 1);
        let handle = std::thread::Builder::new()
            .name("bag-writer".into())
            .spawn(move || {
                let mut faults = (ch, faults);
                let mut error = None;
                'batches: for mut batch in rx.iter() {
                    for tick in &batch.ticks[..batch.len] {
                        // A slot of a tick not recorded may hold a feed from its last use.
                        if tick.recorded {
                            tick.feed.replay(&model, &mut sensors);
                        }
                        let r = write(&mut rec, &mut msgs, &topics, &mut faults, tick, &sensors);
                        sensors.clear();
                        if let Err(e) = r {
                            error = Some(e);
                            break 'batches;
                        }
                    }
                    batch.len = 0;
                    // The simulation may have stopped taking buffers back.
                    let _ = pool_tx.try_send(batch);
                }
                // Closing the channel here (not at the join) stops a
                // simulation that is still sending.
                drop(rx);
                (error, rec.finish())
            })
            .map_err(|source| RecordError::Thread { path: dir, source })?;
        Ok(BagThread {
            items: Some(tx),
            pool,
            pending: Batch::default(),
            handle,
            every_ticks,
            batch_len,
            waited_secs: 0.0,
        })
    }

    /// Queues tick `s` for the thread if it is one to record, with what
    /// the sensors read up to it (`feed`, then emptied) and the fault list
    /// if it changed. Hands the ticks over `BATCH_TICKS` simulated ticks'
    /// worth at a time, and waits while the thread is `IN_FLIGHT_TICKS`
    /// behind.
    pub fn send(&mut self, s: &Sample, feed: &mut SensorFeed, faults: Option<FaultState>) -> Result<(), Stopped> {
        // As `TelemetryRecorder::record` decides; the sensors' batch ends there.
        let recorded = s.tick.is_multiple_of(self.every_ticks);
        if !recorded && faults.is_none() {
            return Ok(());
        }
        let tick = self.pending.push();
        tick.recorded = recorded;
        if recorded {
            tick.sample.copy_from(s);
            feed.move_to(&mut tick.feed);
        }
        tick.faults = faults;
        if self.pending.len == self.batch_len {
            self.hand_over()?;
        }
        Ok(())
    }

    /// Sends the pending ticks and takes an empty batch from the pool.
    fn hand_over(&mut self) -> Result<(), Stopped> {
        let empty = self.pool.try_recv().unwrap_or_default();
        let batch = std::mem::replace(&mut self.pending, empty);
        let tx = self.items.as_ref().ok_or(Stopped)?;
        match tx.try_send(batch) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(batch)) => {
                // The writer is the bottleneck: wait, and say how long.
                let start = Instant::now();
                tx.send(batch).map_err(|_| Stopped)?;
                self.waited_secs += start.elapsed().as_secs_f64();
                Ok(())
            }
            Err(TrySendError::Disconnected(_)) => Err(Stopped),
        }
    }

    /// Wall time the simulation has waited for the writer so far (s): the
    /// share of the run that recording, not simulating, took.
    pub fn waited_secs(&self) -> f64 {
        self.waited_secs
    }

    /// Waits for the thread to write everything sent and finish the bag.
    pub fn finish(mut self) -> Outcome {
        if self.pending.len > 0 {
            // Stopped: the thread's error is in its outcome.
            let _ = self.hand_over();
        }
        drop(self.items.take());
        match self.handle.join() {
            Ok(outcome) => outcome,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    }
}

fn write(
    rec: &mut TelemetryRecorder,
    msgs: &mut SensorMessages,
    topics: &SensorTopics,
    (ch, last): &mut (Option<ChannelId>, FaultState),
    tick: &Tick,
    sensors: &Sensors,
) -> Result<(), RecordError> {
    // The fault change first: it took effect at the start of this tick.
    if let Some(m) = tick.faults.as_ref().filter(|m| m.faults != last.faults) {
        rec.write_message(*ch, m.header.stamp.as_nanos().max(0) as u64, m)?;
        last.clone_from(m);
    }
    let s = &tick.sample;
    if tick.recorded && rec.record(s)? {
        topics.write(rec, msgs, s.t_secs, s.carrier_angle_rad, sensors.batch())?;
    }
    Ok(())
}
