"""One typestore loader: rosbags typestores with Jazzy's interfaces and the project's own.

:func:`make_typestore` gives Jazzy's interfaces (std_msgs, sensor_msgs, diagnostic_msgs, ...)
plus the ``ted_array_msgs`` types parsed from the installed .msg files
(``share/ted_array_msgs/msg`` through the ament index), so that a bag carries complete
message definitions (mcap schemas, sqlite3 ``message_definitions``) and the RIHS01 type
hashes rosidl computes. :func:`typestore_from_definition` reads a type as a bag defines it
(a bag recorded with an earlier definition decodes as it was written). Every failure is a
:class:`BagError` with a clear message.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rosbags.interfaces import Nodetype
from rosbags.interfaces.typing import FieldDesc, Typesdict
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ted_array_driver.core.errors import BagError

# The package with the project's interfaces.
MSG_PACKAGE = 'ted_array_msgs'


def package_msg_directory(package: str) -> Path:
    """Return ``share/<package>/msg`` of an installed interface package (ament index).

    Raises:
        BagError: the package is not installed or has no msg directory.

    """
    try:
        share = Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError) as err:
        msg = f'interface package {package!r} is not installed (not in the ament index)'
        raise BagError(msg) from err
    directory = share / 'msg'
    if not directory.is_dir():
        msg = f'interface package {package!r} has no msg directory in {share}'
        raise BagError(msg)
    return directory


def msg_types_from_directory(directory: Path, package: str) -> Typesdict:
    """Parse every ``<Name>.msg`` of ``directory`` as ``<package>/msg/<Name>``.

    Raises:
        BagError: no .msg file there, or one that does not parse.

    """
    files = sorted(directory.glob('*.msg'))
    if not files:
        msg = f'no .msg files in {directory}'
        raise BagError(msg)
    types: Typesdict = {}
    for path in files:
        try:
            types.update(get_types_from_msg(path.read_text('utf-8'), f'{package}/msg/{path.stem}'))
        except (OSError, TypesysError) as err:
            msg = f'cannot parse message definition {path}: {err}'
            raise BagError(msg) from err
    return types


def jazzy_typestore() -> Typestore:
    """Return a typestore with the interfaces of ROS 2 Jazzy (rosbags' snapshot of them)."""
    return get_typestore(Stores.ROS2_JAZZY)


def make_typestore(packages: Sequence[str] = (MSG_PACKAGE,)) -> Typestore:
    """Return Jazzy's typestore plus every message type of the installed ``packages``.

    Raises:
        BagError: a package is not installed, or its definitions conflict with Jazzy's.

    """
    store = jazzy_typestore()
    for package in packages:
        _register(store, msg_types_from_directory(package_msg_directory(package), package))
    return store



def typestore_from_definition(msgtype: str, text: str) -> Typestore | None:
    """Return a typestore that knows ``msgtype`` as ``text`` (ros2msg) defines it.

    None when the definition does not parse or is incomplete (the caller falls back to the
    installed interfaces).
    """
    store = get_typestore(Stores.EMPTY)
    try:
        store.register(get_types_from_msg(text, msgtype))
    except (TypesysError, ValueError, KeyError):
        return None
    return store


def add_message_types(store: Typestore, msgtypes: Iterable[str]) -> None:
    """Make sure ``store`` knows ``msgtypes`` and the types they use, loading installed ones.

    A type the store lacks (``pkg/msg/Name``) is parsed from the installed
    ``share/pkg/msg/Name.msg``; so are, recursively, the types its fields refer to.

    Raises:
        BagError: a type (named in the message) has no installed definition.

    """
    pending = [t for t in msgtypes if t not in store.fielddefs]
    while pending:
        msgtype = pending.pop()
        if msgtype in store.fielddefs:
            continue
        package, kind, name = _split_msgtype(msgtype)
        if kind != 'msg':
            msg = f'cannot record type {msgtype!r}: only message types (pkg/msg/Name) can be'
            raise BagError(msg)
        path = package_msg_directory(package) / f'{name}.msg'
        if not path.is_file():
            msg = f'no message definition for {msgtype!r}: {path} does not exist'
            raise BagError(msg)
        try:
            types = get_types_from_msg(path.read_text('utf-8'), msgtype)
        except (OSError, TypesysError) as err:
            msg = f'cannot parse message definition {path}: {err}'
            raise BagError(msg) from err
        _register(store, types)
        pending.extend(
            ref for _, fields in types.values() for _, desc in fields
            if (ref := _referenced_type(desc)) is not None and ref not in store.fielddefs)


def message_definition(store: Typestore, msgtype: str) -> str:
    """Return the ros2msg definition of ``msgtype`` with its dependencies, as bags carry it.

    Raises:
        BagError: the store does not know the type or one it uses.

    """
    try:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    except (KeyError, TypesysError) as err:
        msg = f'the typestore has no complete definition of {msgtype!r} ({err})'
        raise BagError(msg) from err
    return text


def _register(store: Typestore, types: Typesdict) -> None:
    try:
        store.register(types)
    except TypesysError as err:
        msg = f'conflicting message definitions: {err}'
        raise BagError(msg) from err


def _split_msgtype(msgtype: str) -> tuple[str, str, str]:
    parts = msgtype.split('/')
    if len(parts) != 3 or not all(parts):
        msg = f'invalid message type name {msgtype!r}: expected pkg/msg/Name'
        raise BagError(msg)
    return parts[0], parts[1], parts[2]


def _referenced_type(desc: FieldDesc) -> str | None:
    if desc[0] == Nodetype.NAME:
        return desc[1]
    if desc[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        inner = desc[1][0]
        return inner[1] if inner[0] == Nodetype.NAME else None
    return None
