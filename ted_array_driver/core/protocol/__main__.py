"""``python -m ted_array_driver.core.protocol``: print the bus-load budget."""

from __future__ import annotations

import sys
from collections.abc import Iterable

from ted_array_driver.core.protocol.bus_budget import bus_load
from ted_array_driver.core.protocol.spec import Profile


def main(argv: Iterable[str] = ()) -> int:
    """Print the bus-load budget of the default and the alternative configurations."""
    cases = (
        ('Classic CAN 1 Mbit/s, 12 boards, 50 Hz reports (default classic)',
         bus_load(12, 50.0, Profile.CLASSIC)),
        ('Classic CAN 1 Mbit/s, 12 boards, 200 Hz reports (does not fit)',
         bus_load(12, 200.0, Profile.CLASSIC)),
        ('Classic CAN 1 Mbit/s, 12 boards, 100 Hz reports',
         bus_load(12, 100.0, Profile.CLASSIC)),
        ('CAN FD 1 Mbit/s nominal / 5 Mbit/s data, 12 boards, 200 Hz reports (default FD)',
         bus_load(12, 200.0, Profile.FD)),
        ('CAN FD 1 Mbit/s nominal / 2 Mbit/s data, 12 boards, 200 Hz reports',
         bus_load(12, 200.0, Profile.FD, 1e6, 2e6)),
    )
    for title, load in cases:
        print(f'{title}: {100 * load.fraction:.1f} %\n\n{load.table()}\n')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
