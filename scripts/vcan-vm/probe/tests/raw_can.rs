//! Raw CAN sockets on a vcan interface: what the bench's SocketCAN bus needs from the
//! kernel. Fails (never skips) when the interface is missing: it exists to prove vcan
//! works where it runs.
use socketcan::{
    CanAnyFrame, CanFdFrame, CanFdSocket, CanFrame, CanSocket, EmbeddedFrame, Id, Socket,
    StandardId,
};
use std::time::Duration;

// Only a guard against hanging forever when no frame comes; nothing is timed.
const READ_GUARD: Duration = Duration::from_secs(10);

fn std_id(raw: u16) -> StandardId {
    StandardId::new(raw).expect("test ids are 11-bit constants")
}

#[test]
fn classic_frame_goes_from_one_socket_to_another() {
    let iface = vcan_vm_probe::iface();
    let rx = CanSocket::open(&iface).unwrap_or_else(|e| panic!("open {iface} for rx: {e}"));
    let tx = CanSocket::open(&iface).unwrap_or_else(|e| panic!("open {iface} for tx: {e}"));
    let sent = CanFrame::new(
        std_id(0x1A0),
        &[0x00, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77],
    )
    .expect("8 bytes fit a classic frame");
    tx.write_frame(&sent).expect("write_frame");
    loop {
        let got = rx
            .read_frame_timeout(READ_GUARD)
            .expect("no frame came back on the rx socket");
        if got.id() == Id::Standard(std_id(0x1A0)) {
            assert_eq!(got.data(), sent.data());
            break;
        }
    }
}

#[test]
fn fd_frame_of_64_bytes_goes_through() {
    let iface = vcan_vm_probe::iface();
    let rx = CanFdSocket::open(&iface).unwrap_or_else(|e| panic!("open {iface} (FD) rx: {e}"));
    let tx = CanFdSocket::open(&iface).unwrap_or_else(|e| panic!("open {iface} (FD) tx: {e}"));
    let payload: Vec<u8> = (0..64u8).collect();
    let sent = CanFdFrame::new(std_id(0x2B0), &payload).expect("64 bytes fit an FD frame");
    tx.write_frame(&sent).expect("write_frame (FD)");
    loop {
        match rx
            .read_frame_timeout(READ_GUARD)
            .expect("no FD frame came back")
        {
            CanAnyFrame::Fd(got) if got.id() == Id::Standard(std_id(0x2B0)) => {
                assert_eq!(got.data(), &payload[..]);
                break;
            }
            _ => continue,
        }
    }
}
