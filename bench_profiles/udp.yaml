# udp — the same virtual devices as `vcan`, on python-can `udp_multicast` instead of SocketCAN: no
# kernel module, no root, any host. One process serves the devices, another runs the bench:
#   arssp-hil sim serve --profile udp        (the devices keep wall time: the bench paces realtime)
#   arssp-hil run paper-sim --profile udp
# For lockstep across the two, add `--set devices.clock=sync` to both commands.
# Each channel has a multicast group and UDP port of its own (`bus_kwargs`: any python-can bus
# keyword). Each channel hears only its own group (the bench turns Linux's IP_MULTICAST_ALL off),
# so a second bench on this host needs groups of its own; ports of its own keep it simplest.
name: udp
extends: vcan
description: Virtual devices served on python-can udp_multicast groups and ptys by `arssp-hil sim serve`

devices:
  can:
    actuators: {interface: udp_multicast, channel: 239.74.0.1, bitrate: 1000000, bus_kwargs: {port: 43201}}
    sensors: {interface: udp_multicast, channel: 239.74.0.2, bitrate: 1000000, bus_kwargs: {port: 43202}}
