//! Termination requests in a process of their own (a raised signal sets the flag for the whole
//! process, so this is not a unit test beside the transport's).

use dfac_ipc::process::{check, handle_termination, request, termination, Interrupted};

#[test]
fn a_raised_signal_is_a_termination_request_not_a_death() {
    handle_termination().unwrap();
    handle_termination().unwrap(); // idempotent
    assert_eq!(check(), Ok(()));
    // SAFETY: raise(3) with a signal whose handler is installed above.
    unsafe { libc::raise(libc::SIGTERM) };
    // The handler has run when raise returns (same thread, signal not blocked).
    assert_eq!(
        termination(),
        Some(Interrupted {
            signal: libc::SIGTERM
        })
    );
    assert_eq!(check().unwrap_err().exit_code(), 143);
    // The first request is the one kept.
    request(libc::SIGINT);
    assert_eq!(termination().map(|i| i.signal), Some(libc::SIGTERM));
}
