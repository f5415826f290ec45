//! The tick protocol's wake-ups: an iceoryx2 event whose trigger is a futex in the event's own
//! shared memory, and the iceoryx2 service that uses it ([`Service`]).
//!
//! iceoryx2's inter-process event on Linux is a unix datagram socket per listener: a notify is a
//! `sendto`, and a timed wait sets the socket blocking and its timeout, receives, and sets it
//! non-blocking again to drain it (four `fcntl`, a `setsockopt` and two `recvfrom` at every
//! wait). Its other shared-memory trigger, a semaphore, waits with a timeout by polling (sleep and
//! look again). Here the trigger is a counter in the event's shared memory: a notify adds one
//! and makes a system call (`FUTEX_WAKE`) only if the listener is asleep; a wait compares the
//! counter with the last one it drained and sleeps on it (`FUTEX_WAIT`, with the timeout) only
//! if nothing came. Everything above the trigger (event ids, the "already notified" mark that
//! spares a notifier its system call, clean-up of a dead process's resources) is iceoryx2's
//! own [`EventImpl`], unchanged.

use core::fmt::Debug;
use core::marker::PhantomData;
use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::sync::atomic::{AtomicU32, Ordering};
use core::time::Duration;
use std::time::Instant;

use iceoryx2::service::internal::ServiceInternal;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_bb_system_types::file_name::FileName;
use iceoryx2_bb_system_types::path::Path;
use iceoryx2_cal::dynamic_storage::{self, DynamicStorage};
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::event_state::EventState;
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State, WaiterInterface};
use iceoryx2_cal::event::{ListenerCreateError, ListenerWaitError, NotifierNotifyError, NotifierOpenError};
use iceoryx2_cal::named_concept::{NamedConceptPathHintRemoveError, NamedConceptRemoveError};
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;

/// The trigger's state, in the event's shared memory beside iceoryx2's own.
#[derive(Debug)]
#[repr(C)]
pub struct FutexMgmt {
    /// Notifications so far (wrapping): the futex word.
    count: AtomicU32,
    /// Listeners asleep on `count`, or about to be: only then does a notify make a system call.
    sleepers: AtomicU32,
}

// SAFETY: two plain atomics, no pointer; the same layout in every process (`repr(C)`).
unsafe impl ZeroCopySend for FutexMgmt {}

/// The notifier's side: a pointer into the listener's shared memory, which the notifier's
/// iceoryx2 handle keeps mapped for as long as this lives.
#[derive(Debug)]
pub struct FutexNotifier<E, S> {
    mgmt: *const FutexMgmt,
    _state: PhantomData<(E, S)>,
}

// SAFETY: it only reads and writes atomics in shared memory, which any thread may.
unsafe impl<E, S> Send for FutexNotifier<E, S> {}
// SAFETY: as above.
unsafe impl<E, S> Sync for FutexNotifier<E, S> {}

impl<E, S> Abandonable for FutexNotifier<E, S> {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl<E: EventState, S: DynamicStorage<State<E, FutexMgmt>>> HandlerInterface<E, FutexMgmt, S> for FutexNotifier<E, S> {
    fn open(_name: &FileName, _config: &Configuration, mgmt: &FutexMgmt) -> Result<Self, NotifierOpenError> {
        Ok(Self { mgmt, _state: PhantomData })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        // SAFETY: the handle that owns this trigger keeps the storage mapped (see the type).
        let mgmt = unsafe { &*self.mgmt };
        mgmt.count.fetch_add(1, Ordering::SeqCst);
        // Either the listener counted itself asleep before this load, and is woken, or its
        // `FUTEX_WAIT` reads the count after the increment above and does not sleep.
        if mgmt.sleepers.load(Ordering::SeqCst) > 0 {
            futex_wake(&mgmt.count);
        }
        Ok(())
    }
}

/// The listener's side.
#[derive(Debug)]
pub struct FutexWaiter<E, S> {
    mgmt: *const FutexMgmt,
    /// The count at the last drain: a wait returns as soon as the count differs.
    drained: AtomicU32,
    _state: PhantomData<(E, S)>,
}

// SAFETY: as for the notifier; `drained` is an atomic of its own.
unsafe impl<E, S> Send for FutexWaiter<E, S> {}
// SAFETY: as above.
unsafe impl<E, S> Sync for FutexWaiter<E, S> {}

impl<E, S> Abandonable for FutexWaiter<E, S> {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl<E, S> FutexWaiter<E, S> {
    fn mgmt(&self) -> &FutexMgmt {
        // SAFETY: the listener's iceoryx2 handle owns the storage and keeps it mapped.
        unsafe { &*self.mgmt }
    }

    /// Until the count differs from the last drained, or `deadline` passes (`None`: never).
    fn wait_until(&self, deadline: Option<Instant>) -> Result<(), ListenerWaitError> {
        let mgmt = self.mgmt();
        loop {
            let seen = mgmt.count.load(Ordering::SeqCst);
            if seen != self.drained.load(Ordering::Relaxed) {
                return Ok(());
            }
            let left = match deadline {
                Some(d) => match d.checked_duration_since(Instant::now()) {
                    Some(left) if !left.is_zero() => Some(left),
                    _ => return Ok(()),
                },
                None => None,
            };
            mgmt.sleepers.fetch_add(1, Ordering::SeqCst);
            let slept = futex_wait(&mgmt.count, seen, left);
            mgmt.sleepers.fetch_sub(1, Ordering::SeqCst);
            match slept {
                // Woken, the count already moved on, or the time is up: the loop looks again.
                Ok(()) => {}
                Err(libc::EAGAIN | libc::ETIMEDOUT) => {}
                Err(libc::EINTR) => return Err(ListenerWaitError::InterruptSignal),
                Err(_) => return Err(ListenerWaitError::InternalFailure),
            }
        }
    }
}

impl<E: EventState, S: DynamicStorage<State<E, FutexMgmt>>> WaiterInterface<E, FutexMgmt, S> for FutexWaiter<E, S> {
    const IS_FILE_DESCRIPTOR_BASED: bool = false;

    unsafe fn remove(_name: &FileName, _config: &Configuration) -> Result<bool, NamedConceptRemoveError> {
        // Nothing outside the event's storage, which iceoryx2 removes.
        Ok(true)
    }

    fn remove_path_hint(_value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        Ok(())
    }

    fn create(_name: &FileName, _config: &Configuration, mgmt: &mut MaybeUninit<FutexMgmt>) -> Result<Self, ListenerCreateError> {
        let mgmt = mgmt.write(FutexMgmt { count: AtomicU32::new(0), sleepers: AtomicU32::new(0) });
        Ok(Self { mgmt, drained: AtomicU32::new(0), _state: PhantomData })
    }

    fn try_wait(&self) -> Result<(), ListenerWaitError> {
        // Nothing to wait for: iceoryx2 empties the buffer (`empty_buffer`) and reads the event
        // ids right after any wait.
        Ok(())
    }

    fn timed_wait(&self, timeout: Duration) -> Result<(), ListenerWaitError> {
        self.wait_until(Some(Instant::now() + timeout))
    }

    fn blocking_wait(&self) -> Result<(), ListenerWaitError> {
        self.wait_until(None)
    }

    /// Called by iceoryx2 just before it reads the event ids: whatever is notified after this
    /// wakes the next wait.
    fn empty_buffer(&self) -> Result<(), ListenerWaitError> {
        self.drained.store(self.mgmt().count.load(Ordering::SeqCst), Ordering::Relaxed);
        Ok(())
    }
}

/// `FUTEX_WAIT` on a word in shared memory (not the private variant: the notifier is another
/// process): sleeps while `*word == expected`, for at most `timeout`. The error is the errno.
fn futex_wait(word: &AtomicU32, expected: u32, timeout: Option<Duration>) -> Result<(), i32> {
    let ts = timeout.map(|t| libc::timespec { tv_sec: t.as_secs().min(i64::MAX as u64) as libc::time_t, tv_nsec: t.subsec_nanos() as libc::c_long });
    let ts_ptr = ts.as_ref().map_or(core::ptr::null(), |t| t as *const libc::timespec);
    // SAFETY: `word` is a valid, aligned u32 for the call; the timespec outlives it.
    let r = unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAIT, expected, ts_ptr, core::ptr::null::<u32>(), 0u32) };
    if r == 0 { Ok(()) } else { Err(std::io::Error::last_os_error().raw_os_error().unwrap_or(0)) }
}

/// `FUTEX_WAKE` of every sleeper on `word` (one listener; a count left by a killed one costs
/// nothing).
fn futex_wake(word: &AtomicU32) {
    // SAFETY: as above; a wake cannot fail on a valid address.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, i32::MAX, core::ptr::null::<libc::timespec>(), core::ptr::null::<u32>(), 0u32) };
}

/// The event of [`Service`]: iceoryx2's counting bit set of event ids and its shared-memory
/// storage, on the futex trigger.
pub type FutexEvent = EventImpl<
    RelocatableCountingBitSet,
    FutexMgmt,
    dynamic_storage::posix_shared_memory::Storage<State<RelocatableCountingBitSet, FutexMgmt>>,
    FutexNotifier<RelocatableCountingBitSet, dynamic_storage::posix_shared_memory::Storage<State<RelocatableCountingBitSet, FutexMgmt>>>,
    FutexWaiter<RelocatableCountingBitSet, dynamic_storage::posix_shared_memory::Storage<State<RelocatableCountingBitSet, FutexMgmt>>>,
>;

/// iceoryx2's inter-process service (`iceoryx2::service::ipc::Service`) with [`FutexEvent`] for
/// its events; everything else is the same as that one's.
#[derive(Debug, Clone)]
pub struct Service {}

impl iceoryx2::service::Service for Service {
    type StaticStorage = iceoryx2_cal::static_storage::recommended::Ipc;
    type ConfigSerializer = iceoryx2_cal::serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = iceoryx2_cal::dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = iceoryx2_cal::bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = iceoryx2_cal::dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = iceoryx2_cal::hash::recommended::Recommended;
    type SharedMemory = iceoryx2_cal::shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = iceoryx2_cal::resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = iceoryx2_cal::zero_copy_connection::recommended::Ipc;
    type Event = FutexEvent;
    type Monitoring = iceoryx2_cal::monitoring::recommended::Ipc;
    type Reactor = iceoryx2_cal::reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = iceoryx2_cal::arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> = iceoryx2_cal::dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = iceoryx2_cal::shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl ServiceInternal<Service> for Service {}
