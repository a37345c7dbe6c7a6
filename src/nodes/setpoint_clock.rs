//! The 50 Hz setpoint stream's timer: a fixed rate, whose phase drifts slowly
//! onto one grid shared by every stream in the process.
//!
//! A stream restarts its period when a new plan's first setpoint goes out at
//! once (that setpoint does not wait for the next tick), so the UAVs composed
//! in one process (`uav_nodes`) would tick at as many phases as they have
//! plans. On one grid, a tick's setpoints of all of them are written in one
//! burst, which RustDDS sends as one datagram per receiver (see
//! `src/bin/uav_nodes.rs`). Each tick moves the phase at most
//! [`MAX_SLEW_FRACTION`] of a period toward the grid, so an interval never
//! differs from the period by more than that; after a restart the streams are
//! back on the grid within half a period's worth of such steps (at 50 Hz:
//! 20 ticks, 0.4 s, at most).

use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::task::{Context, Poll, Waker};
use std::time::{Duration, Instant};

/// The most one interval is shortened or lengthened to reach the grid, as a
/// fraction of the period: 0.5 ms at 50 Hz.
pub const MAX_SLEW_FRACTION: f64 = 0.025;

/// The process's grid origin: every clock's ticks fall, once settled, on
/// whole periods after it.
fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

/// The deadline after one at `fired_ns` (nanoseconds on the grid's clock),
/// seen at `now_ns`: a period later, skipping the periods already past (as
/// tokio's `MissedTickBehavior::Skip` does), then moved toward the nearest
/// grid point by at most `max_slew_ns`.
pub fn next_deadline_ns(fired_ns: u128, now_ns: u128, period_ns: u128, max_slew_ns: u128) -> u128 {
    let period_ns = period_ns.max(1);
    let mut next = fired_ns + period_ns;
    if next <= now_ns {
        next += (now_ns - next) / period_ns * period_ns + period_ns;
    }
    let phase = next % period_ns;
    let slewed = if phase * 2 > period_ns {
        // Before the next grid point: lengthen.
        next + (period_ns - phase).min(max_slew_ns)
    } else {
        // After the last one: shorten.
        next - phase.min(max_slew_ns)
    };
    // Shortened into the past (the tick woke late): the next period instead,
    // never two ticks at once.
    if slewed <= now_ns {
        slewed + period_ns
    } else {
        slewed
    }
}

/// A setpoint timer: [`tick`](Self::tick) completes once a period.
#[derive(Debug)]
pub struct SetpointClock {
    period_ns: u128,
    max_slew_ns: u128,
    /// The next deadline, in nanoseconds after [`epoch`].
    next_ns: u128,
    /// Ticks skipped because a tick woke more than a period late.
    missed: u64,
}

impl SetpointClock {
    /// A clock of `period`, whose first tick is due now.
    pub fn new(period: Duration) -> Self {
        let period_ns = period.as_nanos().max(1);
        Self {
            period_ns,
            // Whole nanoseconds of a float fraction: exact enough, never negative.
            max_slew_ns: (period_ns as f64 * MAX_SLEW_FRACTION) as u128,
            next_ns: since_epoch_ns(),
            missed: 0,
        }
    }

    /// Ticks skipped so far: each tick that woke more than a period after
    /// it was due skipped the ticks due meanwhile (a setpoint each).
    pub fn missed_ticks(&self) -> u64 {
        self.missed
    }

    /// Waits for the next tick. Cancel safe: dropped before it completes,
    /// the tick stays due.
    pub async fn tick(&mut self) {
        let due = epoch() + Duration::from_nanos(u64::try_from(self.next_ns).unwrap_or(u64::MAX));
        PreciseSleep::until(due).await;
        let now_ns = since_epoch_ns();
        let late_ns = now_ns.saturating_sub(self.next_ns);
        let skipped = u64::try_from(late_ns / self.period_ns).unwrap_or(u64::MAX);
        self.missed = self.missed.saturating_add(skipped);
        self.next_ns = next_deadline_ns(self.next_ns, now_ns, self.period_ns, self.max_slew_ns);
    }

    /// The next tick a period from now (a setpoint just went out).
    pub fn reset(&mut self) {
        let now = since_epoch_ns();
        self.next_ns = next_deadline_ns(now, now, self.period_ns, self.max_slew_ns);
    }
}

/// A sleep to an instant, kept to tens of microseconds rather than tokio's
/// whole milliseconds (tokio's timer rounds a deadline up to the next
/// millisecond of its wheel, which would turn each half-millisecond slew
/// into a step of 0 or 1 ms). One thread per process waits for the earliest
/// deadline and wakes every task then due, together: the streams on one grid
/// still write their tick in one burst.
#[derive(Debug)]
struct PreciseSleep {
    deadline: Instant,
    slot: Option<Slot>,
}

impl PreciseSleep {
    fn until(deadline: Instant) -> Self {
        Self {
            deadline,
            slot: None,
        }
    }
}

impl Future for PreciseSleep {
    type Output = ();

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<()> {
        if Instant::now() >= self.deadline {
            return Poll::Ready(());
        }
        match &self.slot {
            Some(slot) => {
                if let Ok(mut w) = slot.lock() {
                    *w = Some(cx.waker().clone());
                }
            }
            None => {
                let slot = Arc::new(Mutex::new(Some(cx.waker().clone())));
                if !sleeper().register(self.deadline, Arc::clone(&slot)) {
                    // No timer thread: tokio's timer, to the millisecond.
                    let waker = cx.waker().clone();
                    let deadline = tokio::time::Instant::from_std(self.deadline);
                    match tokio::runtime::Handle::try_current() {
                        Ok(runtime) => {
                            runtime.spawn(async move {
                                tokio::time::sleep_until(deadline).await;
                                waker.wake();
                            });
                        }
                        // Not on a runtime either: poll again at once.
                        Err(_) => waker.wake(),
                    }
                }
                self.slot = Some(slot);
            }
        }
        Poll::Pending
    }
}

impl Drop for PreciseSleep {
    fn drop(&mut self) {
        // Cancelled (another branch of a select won): nothing to wake.
        if let Some(Ok(mut w)) = self.slot.as_ref().map(|s| s.lock()) {
            *w = None;
        }
    }
}

type Slot = Arc<Mutex<Option<Waker>>>;

/// The process's timer thread and its deadlines.
struct Sleeper {
    pending: Mutex<Vec<(Instant, Slot)>>,
    changed: Condvar,
    /// Whether the timer thread runs (cleared if it ever stops).
    running: AtomicBool,
}

impl Sleeper {
    /// Adds a deadline; false if the timer thread could not start.
    fn register(&self, deadline: Instant, slot: Slot) -> bool {
        if !self.running.load(Ordering::Acquire) {
            return false;
        }
        let Ok(mut pending) = self.pending.lock() else {
            return false;
        };
        // The thread sleeps until the earliest deadline: tell it only when
        // this one is earlier (one wake a tick, not one a stream).
        let earliest = pending.iter().map(|(d, _)| *d).min();
        pending.push((deadline, slot));
        if earliest.is_none_or(|e| deadline < e) {
            self.changed.notify_one();
        }
        true
    }

    fn run(&self) {
        let Ok(mut pending) = self.pending.lock() else {
            return;
        };
        loop {
            let now = Instant::now();
            let mut due = Vec::new();
            pending.retain(|(d, slot)| {
                if *d <= now {
                    due.push(Arc::clone(slot));
                    false
                } else {
                    true
                }
            });
            if !due.is_empty() {
                drop(pending);
                for slot in due {
                    let waker = slot.lock().ok().and_then(|mut w| w.take());
                    if let Some(w) = waker {
                        w.wake();
                    }
                }
                pending = match self.pending.lock() {
                    Ok(p) => p,
                    Err(_) => return,
                };
                continue;
            }
            let earliest = pending.iter().map(|(d, _)| *d).min();
            pending = match earliest {
                None => match self.changed.wait(pending) {
                    Ok(p) => p,
                    Err(_) => return,
                },
                Some(e) => match self
                    .changed
                    .wait_timeout(pending, e.saturating_duration_since(now))
                {
                    Ok((p, _)) => p,
                    Err(_) => return,
                },
            };
        }
    }
}

/// The process's timer thread, started on first use. If it cannot start (or
/// ever stops), `register` refuses and the sleeps fall back to tokio's timer.
fn sleeper() -> &'static Sleeper {
    static SLEEPER: Sleeper = Sleeper {
        pending: Mutex::new(Vec::new()),
        changed: Condvar::new(),
        running: AtomicBool::new(true),
    };
    static STARTED: std::sync::Once = std::sync::Once::new();
    STARTED.call_once(|| {
        let started = std::thread::Builder::new()
            .name("setpoint-clock".into())
            .spawn(|| {
                ask_for_short_slices_or_say_so();
                SLEEPER.run();
                // Only a poisoned lock ends it.
                SLEEPER.running.store(false, Ordering::Release);
            });
        if started.is_err() {
            SLEEPER.running.store(false, Ordering::Release);
        }
    });
    &SLEEPER
}

/// The time slice the setpoint threads ask for: the shortest Linux allows.
pub const SHORT_SLICE_NS: u64 = 100_000;

/// Asks the scheduler to give this thread short time slices
/// ([`SHORT_SLICE_NS`]), if it runs under SCHED_OTHER (any other policy is
/// left alone), keeping its nice value.
/// Under Linux's EEVDF scheduler (6.6 on; custom slices since 6.12) a thread
/// with a shorter slice has an earlier virtual deadline when it wakes, so it
/// preempts the followers' Monte Carlo rounds at once instead of waiting out
/// their slice, while it gets no more CPU than before. Measured with 100 UAVs
/// on 2 cores (benches/dds_notes.md, session 16): the stamps' jitter p99 fell
/// from 3.0-4.2 to 0.7-1.0 ms. Needs no privilege; an older kernel accepts
/// and ignores it. Elsewhere than Linux, nothing.
pub fn ask_for_short_slices() -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    {
        let size = u32::try_from(std::mem::size_of::<libc::sched_attr>()).unwrap_or(48);
        let mut attr = libc::sched_attr {
            size,
            sched_policy: 0,
            sched_flags: 0,
            sched_nice: 0,
            sched_priority: 0,
            sched_runtime: 0,
            sched_deadline: 0,
            sched_period: 0,
        };
        // SAFETY: `sched_getattr(0, attr, size, 0)` writes at most `size`
        // bytes into the `sched_attr` it is given, which outlives the call.
        let r = unsafe {
            libc::syscall(
                libc::SYS_sched_getattr,
                0,
                std::ptr::addr_of_mut!(attr),
                size,
                0,
            )
        };
        if r != 0 {
            return Err(std::io::Error::last_os_error());
        }
        // Only a SCHED_OTHER thread: a real-time, batch or idle policy that
        // someone chose for it stays as it is.
        if i64::from(attr.sched_policy) != i64::from(libc::SCHED_OTHER) {
            return Ok(());
        }
        // The policy and nice value as read; only the slice changes.
        attr.size = size;
        attr.sched_flags = 0;
        attr.sched_runtime = SHORT_SLICE_NS;
        // SAFETY: `sched_setattr(0, attr, 0)` reads `size` bytes of a valid,
        // initialised `sched_attr` that outlives the call, and changes only
        // the calling thread's scheduling.
        let r = unsafe { libc::syscall(libc::SYS_sched_setattr, 0, std::ptr::addr_of!(attr), 0) };
        if r != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// This thread's nice value (0 if it cannot be read).
#[cfg(all(test, target_os = "linux"))]
fn current_nice() -> i32 {
    // /proc/thread-self/stat: field 19 is the nice value; the command name
    // (field 2) is in parentheses and may hold spaces.
    std::fs::read_to_string("/proc/thread-self/stat")
        .ok()
        .and_then(|s| {
            let after = s.rsplit_once(')')?.1.to_owned();
            after.split_whitespace().nth(16)?.parse().ok()
        })
        .unwrap_or(0)
}

/// [`ask_for_short_slices`], reporting a refusal on stderr once a process.
pub fn ask_for_short_slices_or_say_so() {
    if let Err(e) = ask_for_short_slices() {
        static SAID: std::sync::Once = std::sync::Once::new();
        SAID.call_once(|| {
            use std::io::Write;
            // Never a panic for a closed stderr.
            let _ = writeln!(
                std::io::stderr(),
                "setpoint threads keep the default time slice: sched_setattr: {e}"
            );
        });
    }
}

fn since_epoch_ns() -> u128 {
    Instant::now().saturating_duration_since(epoch()).as_nanos()
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u128 = 20_000_000;
    const S: u128 = 500_000;

    #[test]
    fn on_the_grid_the_period_is_kept() {
        assert_eq!(next_deadline_ns(5 * P, 5 * P + 30_000, P, S), 6 * P);
    }

    #[test]
    fn off_the_grid_each_interval_moves_at_most_the_slew() {
        // 3 ms after a grid point: shortened by 0.5 ms a tick.
        let mut t = 7 * P + 3_000_000;
        let mut intervals = Vec::new();
        for _ in 0..8 {
            let next = next_deadline_ns(t, t, P, S);
            intervals.push(next - t);
            t = next;
        }
        assert_eq!(intervals[..6], [P - S; 6]);
        assert_eq!(intervals[6..], [P, P]);
        assert_eq!(t % P, 0);
        // 3 ms before one: lengthened.
        let start = 7 * P - 3_000_000;
        let next = next_deadline_ns(start, start, P, S);
        assert_eq!(next - start, P + S);
    }

    #[test]
    fn any_phase_settles_on_the_grid_within_half_a_period_of_slews() {
        let bound = (P / 2).div_ceil(S) + 1;
        for phase in (0..P).step_by(1_234_567) {
            let mut t = 100 * P + phase;
            let mut ticks = 0;
            while t % P != 0 {
                let next = next_deadline_ns(t, t, P, S);
                let interval = next - t;
                assert!(
                    interval.abs_diff(P) <= S,
                    "interval {interval} ns from phase {phase}"
                );
                t = next;
                ticks += 1;
                assert!(ticks <= bound, "phase {phase} not settled in {bound} ticks");
            }
        }
    }

    #[test]
    fn a_late_tick_is_never_followed_by_one_due_already() {
        // Woke 19.8 ms late, 3 ms after a grid point: shortening the next
        // interval by the slew would put it before now.
        let fired = 10 * P + 3_000_000;
        let now = fired + P - 200_000;
        let next = next_deadline_ns(fired, now, P, S);
        assert!(next > now, "next {next} not after now {now}");
        assert_eq!(next, fired + 2 * P - S);
    }

    #[test]
    fn missed_ticks_are_skipped_not_bunched() {
        // Seen 2.5 periods late: the next deadline is in the future, on the grid.
        let next = next_deadline_ns(3 * P, 5 * P + P / 2, P, S);
        assert_eq!(next, 6 * P);
        assert!(next > 5 * P + P / 2);
    }

    /// Test idea: ticks skipped by a stream that woke late went uncounted,
    /// so a UAV could miss setpoints and nobody knew. A tick 4.5 periods
    /// late skips 4, and the clock says so.
    #[tokio::test]
    async fn ticks_skipped_by_a_late_wake_are_counted() {
        let mut c = SetpointClock::new(Duration::from_millis(10));
        c.tick().await;
        // Before the tick reads the clock: the next deadline comes after it,
        // so no more than its elapsed periods can be skipped, however long
        // this thread waits for a core in between.
        let held = Instant::now();
        c.tick().await;
        let before = c.missed_ticks();
        // Held 55 ms (at least) past a tick due within 10.5 ms of now.
        std::thread::sleep(Duration::from_millis(55));
        c.tick().await;
        let skipped = c.missed_ticks() - before;
        let most = held.elapsed().as_millis() as u64 / 10 + 1;
        assert!((4..=most).contains(&skipped), "{skipped}, at most {most}");
    }

    #[tokio::test]
    async fn a_precise_sleep_ends_at_its_deadline_not_the_next_millisecond() {
        let mut late_us = Vec::new();
        for i in 0..20u32 {
            let deadline = Instant::now() + Duration::from_micros(2_300 + 37 * u64::from(i));
            PreciseSleep::until(deadline).await;
            let now = Instant::now();
            assert!(now >= deadline, "woke before the deadline");
            late_us.push((now - deadline).as_micros());
        }
        late_us.sort_unstable();
        // tokio's timer would be up to 1000 us late, on average 500.
        assert!(late_us[10] < 400, "median lateness {} us", late_us[10]);
    }

    #[tokio::test]
    async fn streams_due_together_wake_together_and_a_cancelled_sleep_wakes_nothing() {
        let deadline = Instant::now() + Duration::from_millis(3);
        {
            // Registered, then dropped before its deadline.
            let mut cancelled = std::pin::pin!(PreciseSleep::until(deadline));
            let waker = futures::task::noop_waker();
            assert!(cancelled
                .as_mut()
                .poll(&mut Context::from_waker(&waker))
                .is_pending());
        }
        let woke = futures::future::join_all((0..10).map(|_| async move {
            PreciseSleep::until(deadline).await;
            Instant::now()
        }))
        .await;
        let first = woke.iter().min().copied().unwrap();
        let last = woke.iter().max().copied().unwrap();
        assert!(first >= deadline);
        assert!(
            last - first < Duration::from_millis(1),
            "spread {:?}",
            last - first
        );
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_thread_gets_the_short_slice_and_keeps_its_nice_value() {
        // /proc/thread-self/sched shows the thread's slice (`se.slice`) on
        // kernels with custom slices; the nice value is field 19 of stat.
        std::thread::spawn(|| {
            let nice_before = current_nice();
            ask_for_short_slices().expect("sched_setattr for SCHED_OTHER needs no privilege");
            assert_eq!(current_nice(), nice_before);
            let sched = std::fs::read_to_string("/proc/thread-self/sched").unwrap_or_default();
            if let Some(line) = sched.lines().find(|l| l.starts_with("se.slice")) {
                let ns: u64 = line.rsplit(':').next().unwrap().trim().parse().unwrap();
                assert_eq!(ns, SHORT_SLICE_NS, "{line}");
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_zero_period_does_not_divide_by_zero() {
        assert_eq!(next_deadline_ns(10, 10, 0, 0), 11);
    }
}
