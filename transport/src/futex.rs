//! The wake-up event of the process set: an iceoryx2 `Event` concept whose trigger
//! is a futex word in the listener's shared-memory management block, instead of
//! iceoryx2's default Unix datagram socket.
//!
//! Why: a blocking decision round trip is two wake-ups. With the datagram event each
//! costs a `sendto`, an `epoll_wait` (a socket must be waited on through a WaitSet
//! to have a deadline without per-wait `setsockopt`) and one or two `recvfrom`s;
//! with a futex it is one `FUTEX_WAKE` (skipped when nobody sleeps) and one
//! `FUTEX_WAIT` with a relative timeout (a real kernel sleep, no spinning; unlike
//! iceoryx2's semaphore event, whose `timed_wait` is an adaptive spin/sleep loop).
//! A futex has no file descriptor, so its listener cannot join a WaitSet: every
//! process waits on ONE listener (its wake event, which all its senders notify), so
//! none is needed.
//!
//! Dead peers: a waiter always waits with a timeout, so a notifier that died only
//! costs it that timeout; the management block lives in iceoryx2's dynamic storage
//! and is cleaned with the listener's service like any other event.

use core::fmt::Debug;
use core::marker::PhantomData;
use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::time::Duration;
use std::sync::atomic::{AtomicU32, Ordering};

use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::dynamic_storage::DynamicStorage;
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::event_state::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::event::event_state::EventState;
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State, WaiterInterface};
use iceoryx2_cal::event::{
    FileName, ListenerCreateError, ListenerWaitError, NotifierNotifyError, NotifierOpenError, Path,
};
use iceoryx2_cal::named_concept::{NamedConceptPathHintRemoveError, NamedConceptRemoveError};

/// The shared part: a notification counter (the futex word) and how many waiters
/// sleep on it (so a notifier skips the syscall when nobody does).
#[derive(Debug)]
#[repr(C)]
pub struct FutexMgmt {
    word: AtomicU32,
    sleepers: AtomicU32,
}

// SAFETY: two plain 32-bit atomics, `repr(C)`: the same layout in every process,
// no pointers, valid in shared memory.
unsafe impl ZeroCopySend for FutexMgmt {}

fn futex_wake(word: &AtomicU32) {
    // SAFETY: `word` is a valid, aligned u32 for the duration of the call; a shared
    // (not PRIVATE) futex because the waiter is another process.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAKE,
            i32::MAX,
            std::ptr::null::<libc::timespec>(),
        );
    }
}

/// Sleep while `*word == expected`, at most `timeout`. Returns the errno (0 woken,
/// ETIMEDOUT, EAGAIN if the word had changed, EINTR on a signal).
fn futex_wait(word: &AtomicU32, expected: u32, timeout: Duration) -> i32 {
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(i64::MAX as u64) as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: as in `futex_wake`; `ts` outlives the call (FUTEX_WAIT takes a
    // relative timeout).
    let r = unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            expected,
            &ts as *const libc::timespec,
        )
    };
    if r == 0 {
        0
    } else {
        std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
    }
}

/// The notifier's side of the trigger.
#[derive(Debug)]
pub struct FutexHandle<E, S> {
    // Points into the listener's management block, which the notifier port's
    // storage handle keeps mapped for as long as this handle lives.
    mgmt: NonNull<FutexMgmt>,
    _p: PhantomData<(E, S)>,
}

// SAFETY: only atomics are reached through the pointer.
unsafe impl<E, S> Send for FutexHandle<E, S> {}
// SAFETY: as above.
unsafe impl<E, S> Sync for FutexHandle<E, S> {}

impl<E, S> Abandonable for FutexHandle<E, S> {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl<E: EventState, S: DynamicStorage<State<E, FutexMgmt>>> HandlerInterface<E, FutexMgmt, S>
    for FutexHandle<E, S>
{
    fn open(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &FutexMgmt,
    ) -> Result<Self, NotifierOpenError> {
        Ok(FutexHandle {
            mgmt: NonNull::from(mgmt),
            _p: PhantomData,
        })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        // SAFETY: see the field.
        let m = unsafe { self.mgmt.as_ref() };
        // SeqCst pairs with the waiter's `sleepers` increment then `word` load:
        // either it sees the new word, or we see it asleep and wake it.
        m.word.fetch_add(1, Ordering::SeqCst);
        if m.sleepers.load(Ordering::SeqCst) > 0 {
            futex_wake(&m.word);
        }
        Ok(())
    }
}

/// The listener's side of the trigger.
#[derive(Debug)]
pub struct FutexWaiter<E, S> {
    // Points into the management block of the listener's own storage (kept mapped
    // by the listener port for as long as this waiter lives).
    mgmt: NonNull<FutexMgmt>,
    /// The counter value up to which notifications were consumed.
    seen: AtomicU32,
    _p: PhantomData<(E, S)>,
}

// SAFETY: only atomics are reached through the pointer.
unsafe impl<E, S> Send for FutexWaiter<E, S> {}
// SAFETY: as above.
unsafe impl<E, S> Sync for FutexWaiter<E, S> {}

impl<E, S> Abandonable for FutexWaiter<E, S> {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl<E, S> FutexWaiter<E, S> {
    fn mgmt(&self) -> &FutexMgmt {
        // SAFETY: see the field.
        unsafe { self.mgmt.as_ref() }
    }

    /// Consume pending notifications; true if there were any.
    fn take(&self) -> bool {
        let now = self.mgmt().word.load(Ordering::SeqCst);
        self.seen.swap(now, Ordering::Relaxed) != now
    }

    /// Sleep until notified (true) or `timeout` passed or a signal came (false).
    fn wait(&self, timeout: Duration) -> Result<bool, ListenerWaitError> {
        let start = std::time::Instant::now();
        let m = self.mgmt();
        loop {
            if self.take() {
                return Ok(true);
            }
            let left = match timeout.checked_sub(start.elapsed()) {
                Some(l) if !l.is_zero() => l,
                _ => return Ok(false),
            };
            let expected = self.seen.load(Ordering::Relaxed);
            m.sleepers.fetch_add(1, Ordering::SeqCst);
            let errno = if m.word.load(Ordering::SeqCst) == expected {
                futex_wait(&m.word, expected, left)
            } else {
                0
            };
            m.sleepers.fetch_sub(1, Ordering::SeqCst);
            match errno {
                0 | libc::EAGAIN | libc::ETIMEDOUT => {}
                // A signal: return so the caller can look at its stop flag.
                libc::EINTR => return Ok(false),
                _ => return Err(ListenerWaitError::InternalFailure),
            }
        }
    }
}

impl<E: EventState, S: DynamicStorage<State<E, FutexMgmt>>> WaiterInterface<E, FutexMgmt, S>
    for FutexWaiter<E, S>
{
    const IS_FILE_DESCRIPTOR_BASED: bool = false;

    unsafe fn remove(
        _name: &FileName,
        _config: &Configuration,
    ) -> Result<bool, NamedConceptRemoveError> {
        // Nothing outside the management block (removed with the storage).
        Ok(true)
    }

    fn remove_path_hint(_value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        Ok(())
    }

    fn create(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &mut MaybeUninit<FutexMgmt>,
    ) -> Result<Self, ListenerCreateError> {
        let m = mgmt.write(FutexMgmt {
            word: AtomicU32::new(0),
            sleepers: AtomicU32::new(0),
        });
        Ok(FutexWaiter {
            mgmt: NonNull::from(&*m),
            seen: AtomicU32::new(0),
            _p: PhantomData,
        })
    }

    fn try_wait(&self) -> Result<(), ListenerWaitError> {
        self.take();
        Ok(())
    }

    fn timed_wait(&self, timeout: Duration) -> Result<(), ListenerWaitError> {
        self.wait(timeout).map(|_| ())
    }

    fn blocking_wait(&self) -> Result<(), ListenerWaitError> {
        // Until notified or a signal (the same contract as the socket events).
        self.wait(Duration::from_secs(u32::MAX as u64)).map(|_| ())
    }

    fn empty_buffer(&self) -> Result<(), ListenerWaitError> {
        self.take();
        Ok(())
    }
}

/// The event concept: iceoryx2's event state (counting bit set) and management
/// storage (POSIX shared memory) with the futex trigger.
pub type FutexShmCountingBitSet = EventImpl<
    RelocatableCountingBitSet,
    FutexMgmt,
    iceoryx2_cal::dynamic_storage::posix_shared_memory::Storage<
        State<RelocatableCountingBitSet, FutexMgmt>,
    >,
    FutexHandle<
        RelocatableCountingBitSet,
        iceoryx2_cal::dynamic_storage::posix_shared_memory::Storage<
            State<RelocatableCountingBitSet, FutexMgmt>,
        >,
    >,
    FutexWaiter<
        RelocatableCountingBitSet,
        iceoryx2_cal::dynamic_storage::posix_shared_memory::Storage<
            State<RelocatableCountingBitSet, FutexMgmt>,
        >,
    >,
>;

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::Duration;

    use crate::{create_node, Namespace, Role, WaitMode, Waiter, Waker};

    fn ns(tag: &str) -> Namespace {
        Namespace::new(&format!("futex-{tag}-{}", std::process::id())).unwrap()
    }

    #[test]
    fn a_wake_up_before_the_wait_is_not_lost() {
        let node = create_node(Role::Monitor).unwrap();
        let ns = ns("early");
        let waiter = Waiter::open(
            &node,
            &ns,
            Role::Controller,
            WaitMode::Block,
            Duration::ZERO,
        )
        .unwrap();
        let waker = Waker::open(&node, &ns, Role::Controller).unwrap();
        waker.wake().unwrap();
        // The first poll misses, the wait must return on the pending wake-up (not
        // at the 30 s timeout, after which wait_for would give None).
        let mut polls = 0;
        let got = waiter
            .wait_for::<(), crate::TransportError>(Duration::from_secs(30), || {
                polls += 1;
                Ok((polls >= 2).then_some(()))
            })
            .unwrap();
        assert_eq!(got, Some(()));
    }

    #[test]
    fn a_sleeping_waiter_is_woken_from_another_thread() {
        let ns = ns("thread");
        let node = create_node(Role::Monitor).unwrap();
        let waiter = Waiter::open(
            &node,
            &ns,
            Role::Controller,
            WaitMode::Block,
            Duration::ZERO,
        )
        .unwrap();
        let flag = Arc::new(AtomicBool::new(false));
        let (f, ns2) = (flag.clone(), ns.clone());
        let t = std::thread::spawn(move || {
            let node = create_node(Role::Monitor).unwrap();
            let waker = Waker::open(&node, &ns2, Role::Controller).unwrap();
            std::thread::sleep(Duration::from_millis(20));
            f.store(true, Ordering::SeqCst);
            waker.wake().unwrap();
        });
        let got = waiter
            .wait_for::<(), crate::TransportError>(Duration::from_secs(30), || {
                Ok(flag.load(Ordering::SeqCst).then_some(()))
            })
            .unwrap();
        t.join().unwrap();
        assert_eq!(
            got,
            Some(()),
            "the wake-up was lost (the wait ran into its timeout)"
        );
    }

    #[test]
    fn without_a_wake_up_the_wait_ends_at_its_deadline() {
        let node = create_node(Role::Monitor).unwrap();
        let ns = ns("deadline");
        let waiter = Waiter::open(
            &node,
            &ns,
            Role::Controller,
            WaitMode::Block,
            Duration::ZERO,
        )
        .unwrap();
        let start = std::time::Instant::now();
        let got = waiter
            .wait_for::<(), crate::TransportError>(Duration::from_millis(30), || Ok(None))
            .unwrap();
        assert_eq!(got, None);
        // Correctness, not speed: the wait did not give up before its deadline.
        assert!(start.elapsed() >= Duration::from_millis(30));
    }
}
