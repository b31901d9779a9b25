//! The fitting pool: a fixed set of OS threads, one per core by default, that
//! run the CPU-bound work (fits, detection) off the async runtime.
//!
//! Work arrives in lanes. A lane (one session or one job) runs its items one
//! at a time, in order; the pool serves ready lanes round-robin, so one busy
//! session cannot starve the others. Both queues are bounded: a lane holds at
//! most `depth` items, the pool at most `capacity` items over all lanes.
//! Background lanes (jobs) wait while a live lane is ready, and with more
//! than one thread they never hold every thread: one is always left for
//! live frames.
//!
//! Written by hand rather than with `spawn_blocking` (whose pool grows to 512
//! threads and gives no backpressure) or a channel crate (a lane must be in
//! the ready queue at most once, which needs the lane's own lock anyway).

use std::collections::VecDeque;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// One unit of work: fit a frame, run a step of a job.
pub type Work = Box<dyn FnOnce() + Send + 'static>;

/// What to do when a lane is full.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Overflow {
    /// Drop the lane's oldest pending item to make room (WebSocket streams).
    DropOldest,
    /// Refuse the new item (REST).
    Reject,
    /// Always accept: the next step of work that already holds its place (jobs).
    Continue,
}

/// Why an item was not queued.
#[derive(Copy, Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SubmitError {
    #[error("this session already has {0} frames waiting; slow down")]
    LaneFull(usize),
    #[error("all {0} places of the fitting queue are taken; try again shortly")]
    PoolFull(usize),
    #[error("the service is shutting down")]
    Stopping,
}

/// The pool of fitting threads.
pub struct WorkerPool {
    shared: Arc<Shared>,
    threads: Mutex<Vec<JoinHandle<()>>>,
}

struct Shared {
    ready: Mutex<Ready>,
    wake: Condvar,
    /// Items queued over all lanes.
    pending: AtomicUsize,
    capacity: usize,
}

struct Ready {
    lanes: VecDeque<Arc<Lane>>,
    background: VecDeque<Arc<Lane>>,
    /// Workers running a background item now, and the most that may.
    busy_background: usize,
    max_background: usize,
    stopping: bool,
}

impl Ready {
    fn push(&mut self, lane: Arc<Lane>) {
        if lane.background {
            self.background.push_back(lane);
        } else {
            self.lanes.push_back(lane);
        }
    }

    /// The next lane a worker may take: a live one first.
    fn pop(&mut self) -> Option<Arc<Lane>> {
        if let Some(lane) = self.lanes.pop_front() {
            return Some(lane);
        }
        if self.busy_background >= self.max_background {
            return None;
        }
        let lane = self.background.pop_front()?;
        self.busy_background += 1;
        Some(lane)
    }
}

/// An ordered queue of work for one session or job.
pub struct Lane {
    state: Mutex<LaneState>,
    depth: usize,
    /// Work that may wait for live frames (jobs).
    background: bool,
    pool: Arc<Shared>,
}

struct LaneState {
    items: VecDeque<Work>,
    /// The lane is in the ready queue or on a worker.
    scheduled: bool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Work runs under catch_unwind, so a poisoned lock only means a panic
    // elsewhere in this module; the data is still consistent.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl WorkerPool {
    /// Starts `threads` workers sharing a queue of `capacity` items.
    pub fn start(threads: usize, capacity: usize) -> Arc<WorkerPool> {
        let threads = threads.max(1);
        let shared = Arc::new(Shared {
            ready: Mutex::new(Ready {
                lanes: VecDeque::new(),
                background: VecDeque::new(),
                busy_background: 0,
                max_background: (threads - 1).max(1),
                stopping: false,
            }),
            wake: Condvar::new(),
            pending: AtomicUsize::new(0),
            capacity: capacity.max(1),
        });
        let handles = (0..threads)
            .map(|i| {
                let shared = shared.clone();
                std::thread::Builder::new()
                    .name(format!("glovetrack-fit-{i}"))
                    .spawn(move || worker_loop(&shared))
                    .unwrap_or_else(|e| panic!("cannot start a fitting thread: {e}"))
            })
            .collect();
        Arc::new(WorkerPool {
            shared,
            threads: Mutex::new(handles),
        })
    }

    /// A new, empty lane of live work holding at most `depth` pending items.
    pub fn lane(&self, depth: usize) -> Arc<Lane> {
        self.new_lane(depth, false)
    }

    /// A new, empty lane of work that waits for live work (a job).
    /// How many background lanes run at once.
    pub fn background_capacity(&self) -> usize {
        lock(&self.shared.ready).max_background
    }

    pub fn background_lane(&self, depth: usize) -> Arc<Lane> {
        self.new_lane(depth, true)
    }

    fn new_lane(&self, depth: usize, background: bool) -> Arc<Lane> {
        Arc::new(Lane {
            state: Mutex::new(LaneState {
                items: VecDeque::new(),
                scheduled: false,
            }),
            depth: depth.max(1),
            background,
            pool: self.shared.clone(),
        })
    }

    /// Items waiting over all lanes.
    pub fn pending(&self) -> usize {
        self.shared.pending.load(Ordering::Relaxed)
    }

    /// Refuses new work, lets the workers finish what is queued, and joins them.
    pub fn shutdown(&self) {
        lock(&self.shared.ready).stopping = true;
        self.shared.wake.notify_all();
        let handles = std::mem::take(&mut *lock(&self.threads));
        for h in handles {
            let _ = h.join();
        }
    }
}

impl Drop for WorkerPool {
    fn drop(&mut self) {
        lock(&self.shared.ready).stopping = true;
        self.shared.wake.notify_all();
    }
}

impl Lane {
    /// Queues `work`; returns how many older items were dropped to make room.
    pub fn submit(self: &Arc<Self>, work: Work, overflow: Overflow) -> Result<usize, SubmitError> {
        let pool = &self.pool;
        let mut state = lock(&self.state);
        let mut dropped = 0;
        let lane_full = state.items.len() >= self.depth;
        let pool_full = pool.pending.load(Ordering::Relaxed) >= pool.capacity;
        match overflow {
            Overflow::Continue => {}
            Overflow::Reject if lane_full => return Err(SubmitError::LaneFull(self.depth)),
            Overflow::Reject if pool_full => return Err(SubmitError::PoolFull(pool.capacity)),
            Overflow::Reject => {}
            Overflow::DropOldest if lane_full || pool_full => match state.items.pop_front() {
                Some(_) => {
                    pool.pending.fetch_sub(1, Ordering::Relaxed);
                    dropped = 1;
                }
                None => return Err(SubmitError::PoolFull(pool.capacity)),
            },
            Overflow::DropOldest => {}
        }
        if lock(&pool.ready).stopping {
            return Err(SubmitError::Stopping);
        }
        state.items.push_back(work);
        let depth = pool.pending.fetch_add(1, Ordering::Relaxed) + 1;
        metrics::gauge!("glovetrack_queue_depth").set(depth as f64);
        if !state.scheduled {
            state.scheduled = true;
            drop(state);
            lock(&pool.ready).push(self.clone());
            pool.wake.notify_one();
        }
        Ok(dropped)
    }

    /// Items of this lane waiting for a worker.
    pub fn pending(&self) -> usize {
        lock(&self.state).items.len()
    }

    /// Drops every pending item (the session or job is gone).
    pub fn clear(&self) {
        let n = std::mem::take(&mut lock(&self.state).items).len();
        self.pool.pending.fetch_sub(n, Ordering::Relaxed);
    }
}

fn worker_loop(shared: &Shared) {
    loop {
        let lane = {
            let mut ready = lock(&shared.ready);
            loop {
                if let Some(lane) = ready.pop() {
                    break lane;
                }
                if ready.stopping && ready.lanes.is_empty() && ready.background.is_empty() {
                    return;
                }
                ready = shared.wake.wait(ready).unwrap_or_else(|e| e.into_inner());
            }
        };
        let work = lock(&lane.state).items.pop_front();
        if let Some(work) = work {
            let depth = shared
                .pending
                .fetch_sub(1, Ordering::Relaxed)
                .saturating_sub(1);
            metrics::gauge!("glovetrack_queue_depth").set(depth as f64);
            if catch_unwind(AssertUnwindSafe(work)).is_err() {
                tracing::error!("a work item panicked; its lane goes on");
            }
        }
        if lane.background {
            lock(&shared.ready).busy_background -= 1;
            // A worker held back by the cap may go on.
            shared.wake.notify_one();
        }
        let mut state = lock(&lane.state);
        if state.items.is_empty() {
            state.scheduled = false;
        } else {
            drop(state);
            lock(&shared.ready).push(lane);
            shared.wake.notify_one();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;

    #[test]
    fn items_of_one_lane_run_in_order_while_lanes_interleave() {
        let pool = WorkerPool::start(2, 1000);
        let (tx, rx) = mpsc::channel();
        let lanes: Vec<_> = (0..3).map(|_| pool.lane(100)).collect();
        for i in 0..50 {
            for (l, lane) in lanes.iter().enumerate() {
                let tx = tx.clone();
                lane.submit(
                    Box::new(move || tx.send((l, i)).unwrap_or(())),
                    Overflow::Reject,
                )
                .unwrap();
            }
        }
        drop(tx);
        pool.shutdown();
        let got: Vec<(usize, i32)> = rx.iter().collect();
        assert_eq!(got.len(), 150);
        for l in 0..3 {
            let order: Vec<i32> = got
                .iter()
                .filter(|(k, _)| *k == l)
                .map(|(_, i)| *i)
                .collect();
            assert_eq!(order, (0..50).collect::<Vec<_>>(), "lane {l}");
        }
    }

    #[test]
    fn background_work_leaves_a_thread_for_live_work() {
        let pool = WorkerPool::start(2, 1000);
        let (started_tx, started_rx) = mpsc::channel();
        let (gate_tx, gate_rx) = mpsc::channel::<()>();
        let gate_rx = Arc::new(Mutex::new(gate_rx));
        let jobs: Vec<_> = (0..2).map(|_| pool.background_lane(4)).collect();
        for (k, job) in jobs.iter().enumerate() {
            let (started, gate) = (started_tx.clone(), gate_rx.clone());
            job.submit(
                Box::new(move || {
                    started.send(k).unwrap_or(());
                    lock(&gate).recv().unwrap_or(());
                }),
                Overflow::Reject,
            )
            .unwrap();
        }
        let wait = std::time::Duration::from_millis(300);
        assert_eq!(started_rx.recv_timeout(wait), Ok(0));
        // The second job waits: the other thread is kept for live frames.
        assert!(started_rx.recv_timeout(wait).is_err());
        let (tx, rx) = mpsc::channel();
        let live = pool.lane(4);
        for i in 0..3 {
            let tx = tx.clone();
            live.submit(Box::new(move || tx.send(i).unwrap_or(())), Overflow::Reject)
                .unwrap();
        }
        for i in 0..3 {
            assert_eq!(rx.recv_timeout(wait), Ok(i));
        }
        gate_tx.send(()).unwrap();
        assert_eq!(started_rx.recv_timeout(wait), Ok(1));
        gate_tx.send(()).unwrap();
        pool.shutdown();
    }

    #[test]
    fn a_full_lane_rejects_or_drops_its_oldest_item() {
        let pool = WorkerPool::start(1, 1000);
        let (gate_tx, gate_rx) = mpsc::channel::<()>();
        let blocker = pool.lane(1);
        blocker
            .submit(
                Box::new(move || gate_rx.recv().unwrap_or(())),
                Overflow::Reject,
            )
            .unwrap();
        // The single worker is now blocked, so these stay queued.
        std::thread::sleep(std::time::Duration::from_millis(50));
        let lane = pool.lane(2);
        let (tx, rx) = mpsc::channel();
        let job = |i: u32| -> Work {
            let tx = tx.clone();
            Box::new(move || tx.send(i).unwrap_or(()))
        };
        assert_eq!(lane.submit(job(0), Overflow::Reject), Ok(0));
        assert_eq!(lane.submit(job(1), Overflow::Reject), Ok(0));
        assert_eq!(
            lane.submit(job(2), Overflow::Reject),
            Err(SubmitError::LaneFull(2))
        );
        assert_eq!(lane.submit(job(3), Overflow::DropOldest), Ok(1));
        assert_eq!(lane.pending(), 2);
        gate_tx.send(()).unwrap();
        drop(tx);
        pool.shutdown();
        assert_eq!(rx.iter().collect::<Vec<_>>(), vec![1, 3]);
    }

    #[test]
    fn a_full_pool_rejects_new_work_and_a_panic_does_not_stop_a_worker() {
        let pool = WorkerPool::start(1, 2);
        let (gate_tx, gate_rx) = mpsc::channel::<()>();
        pool.lane(1)
            .submit(
                Box::new(move || gate_rx.recv().unwrap_or(())),
                Overflow::Reject,
            )
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(50));
        let a = pool.lane(4);
        a.submit(Box::new(|| panic!("a bug in a fit")), Overflow::Reject)
            .unwrap();
        let (tx, rx) = mpsc::channel();
        a.submit(Box::new(move || tx.send(7).unwrap_or(())), Overflow::Reject)
            .unwrap();
        let b = pool.lane(4);
        assert_eq!(
            b.submit(Box::new(|| {}), Overflow::Reject),
            Err(SubmitError::PoolFull(2))
        );
        gate_tx.send(()).unwrap();
        assert_eq!(rx.recv_timeout(std::time::Duration::from_secs(5)), Ok(7));
        pool.shutdown();
    }
}
