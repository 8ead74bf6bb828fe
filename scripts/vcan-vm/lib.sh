# shellcheck shell=bash disable=SC2034
# Shared by build, run and selftest: paths, logging, the cache layout.
# Sourced, not executed.

VM_SCRIPTS_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VM_REPO_DIR="$(cd "$VM_SCRIPTS_DIR/../.." && pwd)"
# Downloads and builds live outside git (the repo ignores /.vm-cache).
VM_CACHE="${DCT_VM_CACHE:-$VM_REPO_DIR/.vm-cache}"
# The meta package whose dependency names the kernel we boot; PREEMPT_RT because the
# bench is a real-time program and the VM should run the same scheduler class.
VM_KERNEL_META="${DCT_VM_KERNEL_META:-linux-image-rt-amd64}"
# Everything the guest needs from the kernel, with dependencies resolved at build time.
VM_MODULES=(can can-raw can-bcm can-gw can-dev vcan vxcan
    virtio_pci virtio_console 9pnet_virtio 9p overlay)
# Debian packages the harness uses on the host (qemu) and inside the guest (the guest
# runs the host's own programs, so can-utils and iproute2 must be on the host).
VM_HOST_PACKAGES=(qemu-system-x86 busybox-static cpio can-utils iproute2 kmod xz-utils binutils)

vm_log() { printf 'vcan-vm: %s\n' "$*" >&2; }
vm_die() {
    printf 'vcan-vm: ERROR: %s\n' "$*" >&2
    exit 2
}

# The built artefacts, written by build and read by run.
VM_KERNEL_FILE="$VM_CACHE/kernel"
VM_INITRAMFS_FILE="$VM_CACHE/initramfs.cpio.gz"
VM_KERNEL_VERSION_FILE="$VM_CACHE/kernel-version"

vm_require_built() {
    [[ -f $VM_KERNEL_FILE && -f $VM_INITRAMFS_FILE && -f $VM_KERNEL_VERSION_FILE ]] ||
        vm_die "no VM image in $VM_CACHE: run scripts/vcan-vm/build first"
    command -v qemu-system-x86_64 >/dev/null ||
        vm_die "qemu-system-x86_64 not found: run scripts/vcan-vm/build first"
}
