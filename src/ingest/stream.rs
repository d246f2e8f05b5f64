//! Episodes read in parallel and written in order ([`stream_in_order`]): how ingest, shard
//! ingest and merge keep memory bounded while output bytes never depend on the thread count.

use std::collections::BTreeMap;

use crate::error::Result;

/// Runs `read(i)` for `i` in `from..to` on `readers` threads of their own and hands each
/// result to `write` on the calling thread, in index order, as soon as it and all before it are
/// ready. At most `window` episodes are being read or waiting at once, so memory stays bounded,
/// and reading goes on while an earlier episode is written. The readers are not rayon workers:
/// a worker that waits inside one episode's parallel decoding would pick up the next episode's
/// read and bury the one the writer waits for under it; plain threads only hand their parallel
/// parts to the pool, which works on the oldest first. Results are written strictly in order,
/// so the first failure reported is the lowest-index one and bytes never depend on the thread
/// count. Called from inside the pool (where waiting on it could deadlock), it reads and writes
/// one episode after another instead.
pub(crate) fn stream_in_order<T: Send>(
    from: usize,
    to: usize,
    readers: usize,
    window: usize,
    read: impl Fn(usize) -> Result<T> + Sync,
    mut write: impl FnMut(T) -> Result<()>,
) -> Result<()> {
    use std::sync::{Condvar, Mutex, mpsc};
    if rayon::current_thread_index().is_some() {
        for i in from..to {
            write(read(i)?)?;
        }
        return Ok(());
    }
    struct Gate {
        next: usize,
        written: usize,
        stop: bool,
    }
    let gate = Mutex::new(Gate {
        next: from,
        written: from,
        stop: false,
    });
    let opened = Condvar::new();
    let lock = || gate.lock().unwrap_or_else(|e| e.into_inner());
    let window = window.max(1);
    let (tx, rx) = mpsc::channel::<(usize, Result<T>)>();
    std::thread::scope(|scope| {
        for _ in 0..readers.max(1) {
            let tx = tx.clone();
            let (read, lock, opened) = (&read, &lock, &opened);
            scope.spawn(move || {
                loop {
                    let i = {
                        let mut g = lock();
                        while !g.stop && g.next < to && g.next >= g.written + window {
                            g = opened.wait(g).unwrap_or_else(|e| e.into_inner());
                        }
                        if g.stop || g.next >= to {
                            return;
                        }
                        g.next += 1;
                        g.next - 1
                    };
                    if tx.send((i, read(i))).is_err() {
                        return;
                    }
                }
            });
        }
        drop(tx);
        let mut ready: BTreeMap<usize, Result<T>> = BTreeMap::new();
        let mut result = Ok(());
        for k in from..to {
            let item = loop {
                if let Some(r) = ready.remove(&k) {
                    break r;
                }
                let (i, r) = rx
                    .recv()
                    .expect("every index is read and sent before readers end");
                ready.insert(i, r);
            };
            if let Err(e) = item.and_then(&mut write) {
                result = Err(e);
                break;
            }
            lock().written = k + 1;
            opened.notify_all();
        }
        lock().stop = true;
        opened.notify_all();
        result
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn streamed_episodes_are_written_in_order_within_the_window() {
        let (in_flight, most) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let mut written = Vec::new();
        stream_in_order(
            3,
            40,
            3,
            4,
            |i| {
                let now = in_flight.fetch_add(1, Ordering::SeqCst) + 1;
                most.fetch_max(now, Ordering::SeqCst);
                // later indices finish first now and then
                std::thread::sleep(std::time::Duration::from_micros(
                    ((i * 7919) % 13) as u64 * 100,
                ));
                Ok(i)
            },
            |i| {
                written.push(i);
                in_flight.fetch_sub(1, Ordering::SeqCst);
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(written, (3..40).collect::<Vec<_>>());
        assert!(most.load(Ordering::SeqCst) <= 4, "{:?}", most);
    }

    #[test]
    fn the_lowest_failing_episode_is_reported_and_reading_stops() {
        let read = AtomicUsize::new(0);
        let mut written = Vec::new();
        let err = stream_in_order(
            0,
            200,
            2,
            3,
            |i| {
                read.fetch_add(1, Ordering::SeqCst);
                if i == 9 || i == 10 {
                    Err(Error::Usage(format!("bad {i}")))
                } else {
                    Ok(i)
                }
            },
            |i| {
                written.push(i);
                Ok(())
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("bad 9"), "{err}");
        assert_eq!(written, (0..9).collect::<Vec<_>>());
        assert!(read.load(Ordering::SeqCst) <= 12);
        // a failing write stops it the same way
        let err = stream_in_order(0, 50, 2, 3, Ok, |i| {
            if i == 4 {
                Err(Error::Usage("disk full".into()))
            } else {
                Ok(())
            }
        })
        .unwrap_err();
        assert!(err.to_string().contains("disk full"));
    }

    #[test]
    fn inside_the_pool_episodes_stream_one_by_one() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let written = pool.install(|| {
            let mut w = Vec::new();
            stream_in_order(0, 5, 1, 2, Ok, |i| {
                w.push(i);
                Ok(())
            })
            .map(|_| w)
        });
        assert_eq!(written.unwrap(), vec![0, 1, 2, 3, 4]);
    }
}
