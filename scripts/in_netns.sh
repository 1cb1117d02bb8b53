#!/usr/bin/env bash
# Run a command in a private network namespace whose only interface is loopback, with
# multicast routed to it, so that neither DDS nor the udp_multicast CAN bus can ever send a
# packet off this machine. As root: a plain network namespace; otherwise a user namespace
# (unshare -r) provides the same. If neither is possible, refuse: never run unconfined.
set -euo pipefail
if [ "$#" -eq 0 ]; then
    echo "usage: scripts/in_netns.sh COMMAND [ARG...]" >&2
    exit 2
fi
if [ "${TED_ARRAY_NETNS:-}" = 1 ]; then
    exec "$@"   # already inside
fi
inner='ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && exec "$@"'
export TED_ARRAY_NETNS=1 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
if [ "$(id -u)" = 0 ]; then
    exec unshare --net sh -c "$inner" sh "$@"
fi
if unshare --user --map-root-user --net true 2>/dev/null; then
    exec unshare --user --map-root-user --net sh -c "$inner" sh "$@"
fi
echo "scripts/in_netns.sh: cannot create a private network namespace (need root or user" \
     "namespaces); refusing to run tests that could send multicast off the machine" >&2
exit 1
