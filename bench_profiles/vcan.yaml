# vcan — the same virtual devices as `sim`, but on Linux SocketCAN interfaces vcan0 (actuators) and
# vcan1 (sensors) and on pseudo-terminals, run by `arssp-hil sim serve --profile vcan` in one process
# while the bench (or any other CAN tool) talks to them from another.
#
# Set-up (root): tools/vcan-setup, or by hand:
#   modprobe vcan && ip link add dev vcan0 type vcan && ip link set vcan0 txqueuelen 1000 up
#   (same for vcan1). The default txqueuelen of 10 makes a fast sender hit ENOBUFS (python-can #2004).
name: vcan
extends: sim
description: Virtual devices served on SocketCAN vcan0/vcan1 and ptys by `arssp-hil sim serve`
backend: external
# `sim serve --profile vcan` simulates this profile's plant: (sim's), so the controllers may copy it:
# perfect knowledge, said so in the record. Give a `model:` section (or `model_error:`) to test
# robustness against the served plant.
model: plant

devices:
  can:
    actuators: {interface: socketcan, channel: vcan0, bitrate: 1000000}
    sensors: {interface: socketcan, channel: vcan1, bitrate: 1000000}
  # `arssp-hil sim serve` prints the pty paths and writes them to $XDG_RUNTIME_DIR (or /tmp)
  # /arssp-hil-serve.json; `auto` makes the bench read them from there.
  turntable: {port: auto, remote_arming: true}   # the served twin: no operator to arm it
  autocollimator: {port: auto}
