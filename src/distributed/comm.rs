//! The message passing the compositor needs, as one small trait, and an in-process
//! implementation over threads.

use std::sync::mpsc::{channel, Receiver, Sender};

use crate::error::{Error, Result};

/// Point-to-point and collective messages among `size()` ranks.
///
/// Every rank calls the collective operations ([`all_gather_bytes`](Comm::all_gather_bytes),
/// [`barrier`](Comm::barrier)) in the same order; for the point-to-point ones, both sides know
/// the message's length. Implementations: [`LocalComm`] (threads of one process) and, with
/// feature `mpi`, `MpiComm`.
pub trait Comm {
    /// This rank, in `0..size()`.
    fn rank(&self) -> usize;

    /// Number of ranks.
    fn size(&self) -> usize;

    /// Sends `send` to `peer` and receives `recv.len()` values from it, at once: when both
    /// peers call it with each other, neither waits for the other to receive first.
    fn exchange(&self, peer: usize, send: &[f32], recv: &mut [f32]) -> Result<()>;

    /// Sends `data` to `peer` (which calls [`recv`](Comm::recv) with the same length).
    fn send(&self, peer: usize, data: &[f32]) -> Result<()>;

    /// Receives exactly `data.len()` values from `peer`, waiting for them.
    fn recv(&self, peer: usize, data: &mut [f32]) -> Result<()>;

    /// Every rank's `data`, in rank order, on every rank (lengths may differ).
    fn all_gather_bytes(&self, data: &[u8]) -> Result<Vec<Vec<u8>>>;

    /// Waits until every rank has called it.
    fn barrier(&self) -> Result<()>;
}

/// Checks that `peer` is another rank of `comm`.
pub(crate) fn check_peer(comm: &(impl Comm + ?Sized), peer: usize) -> Result<()> {
    if peer >= comm.size() || peer == comm.rank() {
        return Err(Error::Distributed {
            message: format!(
                "rank {} of {}: no peer rank {peer} to talk to",
                comm.rank(),
                comm.size()
            ),
        });
    }
    Ok(())
}

enum Message {
    Floats(Vec<f32>),
    Bytes(Vec<u8>),
}

/// [`Comm`] among the threads of one process: one channel per ordered pair of ranks.
///
/// Sends never block, so [`exchange`](Comm::exchange) is a send then a receive. A rank whose
/// `LocalComm` is dropped (its thread returned or panicked) makes its peers' receives fail
/// instead of hang.
///
/// ```
/// use volslice::distributed::{Comm, LocalComm};
/// let sums: Vec<f32> = std::thread::scope(|s| {
///     let handles: Vec<_> = LocalComm::group(2)
///         .into_iter()
///         .map(|c| {
///             s.spawn(move || -> volslice::Result<f32> {
///                 let mut got = [0.0];
///                 c.exchange(1 - c.rank(), &[c.rank() as f32 + 1.0], &mut got)?;
///                 Ok(got[0])
///             })
///         })
///         .collect();
///     handles.into_iter().map(|h| h.join().unwrap().unwrap()).collect()
/// });
/// assert_eq!(sums, [2.0, 1.0]);
/// ```
pub struct LocalComm {
    rank: usize,
    to: Vec<Option<Sender<Message>>>,
    from: Vec<Option<Receiver<Message>>>,
}

impl LocalComm {
    /// `n` connected ranks, `result[r]` being rank `r`: hand one to each thread.
    pub fn group(n: usize) -> Vec<LocalComm> {
        let mut comms: Vec<LocalComm> = (0..n)
            .map(|rank| LocalComm {
                rank,
                to: (0..n).map(|_| None).collect(),
                from: (0..n).map(|_| None).collect(),
            })
            .collect();
        for a in 0..n {
            for b in 0..n {
                if a != b {
                    let (tx, rx) = channel();
                    comms[a].to[b] = Some(tx);
                    comms[b].from[a] = Some(rx);
                }
            }
        }
        comms
    }

    fn fail(&self, message: String) -> Error {
        Error::Distributed {
            message: format!("rank {} of {}: {message}", self.rank, self.to.len()),
        }
    }

    fn post(&self, peer: usize, message: Message) -> Result<()> {
        check_peer(self, peer)?;
        self.to[peer]
            .as_ref()
            .ok_or_else(|| self.fail(format!("no channel to rank {peer}")))?
            .send(message)
            .map_err(|_| self.fail(format!("rank {peer} hung up")))
    }

    fn take(&self, peer: usize) -> Result<Message> {
        check_peer(self, peer)?;
        self.from[peer]
            .as_ref()
            .ok_or_else(|| self.fail(format!("no channel from rank {peer}")))?
            .recv()
            .map_err(|_| self.fail(format!("rank {peer} hung up")))
    }

    fn take_floats(&self, peer: usize, data: &mut [f32]) -> Result<()> {
        match self.take(peer)? {
            Message::Floats(v) if v.len() == data.len() => {
                data.copy_from_slice(&v);
                Ok(())
            }
            Message::Floats(v) => Err(self.fail(format!(
                "rank {peer} sent {} values where {} were expected",
                v.len(),
                data.len()
            ))),
            Message::Bytes(_) => Err(self.fail(format!(
                "rank {peer} sent a collective message where a point-to-point one was expected"
            ))),
        }
    }
}

impl Comm for LocalComm {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.to.len()
    }

    fn exchange(&self, peer: usize, send: &[f32], recv: &mut [f32]) -> Result<()> {
        self.post(peer, Message::Floats(send.to_vec()))?;
        self.take_floats(peer, recv)
    }

    fn send(&self, peer: usize, data: &[f32]) -> Result<()> {
        self.post(peer, Message::Floats(data.to_vec()))
    }

    fn recv(&self, peer: usize, data: &mut [f32]) -> Result<()> {
        self.take_floats(peer, data)
    }

    fn all_gather_bytes(&self, data: &[u8]) -> Result<Vec<Vec<u8>>> {
        for peer in (0..self.size()).filter(|&p| p != self.rank) {
            self.post(peer, Message::Bytes(data.to_vec()))?;
        }
        (0..self.size())
            .map(|peer| {
                if peer == self.rank {
                    return Ok(data.to_vec());
                }
                match self.take(peer)? {
                    Message::Bytes(v) => Ok(v),
                    Message::Floats(_) => Err(self.fail(format!(
                        "rank {peer} sent a point-to-point message where a collective one was \
                         expected"
                    ))),
                }
            })
            .collect()
    }

    fn barrier(&self) -> Result<()> {
        self.all_gather_bytes(&[]).map(|_| ())
    }
}

/// Makes every rank agree on failure: each rank passes its own `result`; if any rank failed,
/// every rank (the failing ones included) returns one [`Error::Distributed`] naming each failed
/// rank and its cause (`rank 2 of 4: ...; rank 3 of 4: ...`). Otherwise each gets its own value.
///
/// A collective: every rank calls it at the same point.
pub fn agree<T>(comm: &(impl Comm + ?Sized), result: Result<T>) -> Result<T> {
    let mine = match &result {
        Ok(_) => vec![0u8],
        Err(e) => {
            let mut v = vec![1u8];
            v.extend_from_slice(e.to_string().as_bytes());
            v
        }
    };
    let all = comm.all_gather_bytes(&mine)?;
    let size = comm.size();
    let failures: Vec<String> = all
        .iter()
        .enumerate()
        .filter(|(_, m)| m.first() != Some(&0))
        .map(|(r, m)| {
            let cause = m.get(1..).map(String::from_utf8_lossy).unwrap_or_default();
            format!("rank {r} of {size}: {cause}")
        })
        .collect();
    if failures.is_empty() {
        result
    } else {
        Err(Error::Distributed {
            message: failures.join("; "),
        })
    }
}

fn gathered<const N: usize, T>(
    comm: &(impl Comm + ?Sized),
    values: &[T],
    to_bytes: impl Fn(&T) -> [u8; N],
) -> Result<Vec<Vec<u8>>> {
    let bytes: Vec<u8> = values.iter().flat_map(&to_bytes).collect();
    let all = comm.all_gather_bytes(&bytes)?;
    if let Some((r, m)) = all.iter().enumerate().find(|(_, m)| m.len() != bytes.len()) {
        return Err(Error::Distributed {
            message: format!(
                "rank {} of {}: reducing {} values, but rank {r} gave {}",
                comm.rank(),
                comm.size(),
                values.len(),
                m.len() / N
            ),
        });
    }
    Ok(all)
}

fn reduce<const N: usize, T: Copy>(
    comm: &(impl Comm + ?Sized),
    values: &mut [T],
    to_bytes: impl Fn(&T) -> [u8; N],
    from_bytes: impl Fn([u8; N]) -> T,
    combine: impl Fn(T, T) -> T,
) -> Result<()> {
    let all = gathered(comm, values, to_bytes)?;
    for (i, v) in values.iter_mut().enumerate() {
        let mut acc: Option<T> = None;
        for m in &all {
            let mut b = [0u8; N];
            b.copy_from_slice(&m[i * N..(i + 1) * N]);
            let x = from_bytes(b);
            acc = Some(acc.map_or(x, |a| combine(a, x)));
        }
        if let Some(a) = acc {
            *v = a;
        }
    }
    Ok(())
}

/// Element-wise sum over all ranks (e.g. histograms), saturating; every rank gets the result.
/// Every rank passes the same number of values.
pub fn all_reduce_sum_u64(comm: &(impl Comm + ?Sized), values: &mut [u64]) -> Result<()> {
    reduce(
        comm,
        values,
        |v| v.to_le_bytes(),
        u64::from_le_bytes,
        u64::saturating_add,
    )
}

/// Element-wise sum over all ranks, added in rank order (so every rank gets the same bits).
pub fn all_reduce_sum_f64(comm: &(impl Comm + ?Sized), values: &mut [f64]) -> Result<()> {
    reduce(
        comm,
        values,
        |v| v.to_le_bytes(),
        f64::from_le_bytes,
        |a, b| a + b,
    )
}

/// Element-wise maximum over all ranks.
pub fn all_reduce_max_u64(comm: &(impl Comm + ?Sized), values: &mut [u64]) -> Result<()> {
    reduce(
        comm,
        values,
        |v| v.to_le_bytes(),
        u64::from_le_bytes,
        u64::max,
    )
}

/// Element-wise minimum over all ranks (NaN loses to a number, as in [`f32::min`]).
pub fn all_reduce_min_f32(comm: &(impl Comm + ?Sized), values: &mut [f32]) -> Result<()> {
    reduce(
        comm,
        values,
        |v| v.to_le_bytes(),
        f32::from_le_bytes,
        f32::min,
    )
}

/// Element-wise maximum over all ranks (NaN loses to a number, as in [`f32::max`]).
pub fn all_reduce_max_f32(comm: &(impl Comm + ?Sized), values: &mut [f32]) -> Result<()> {
    reduce(
        comm,
        values,
        |v| v.to_le_bytes(),
        f32::from_le_bytes,
        f32::max,
    )
}
