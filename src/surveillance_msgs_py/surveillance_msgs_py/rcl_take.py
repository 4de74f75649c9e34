"""Messages taken with their publisher's gid: rcl's ``rcl_take_serialized_message`` via ctypes.

rclpy (Jazzy) drops the ``publisher_gid`` of rmw's ``rmw_message_info_t``; rcl returns
it. :class:`SourcedTake` calls rcl on the ``librcl`` rclpy has already loaded and reads
the 16 gid bytes with each serialized message (:mod:`surveillance_msgs_py.sources` gates
on them), drops messages above a size bound, and says whether it can work here at all
(``available``: the libraries are loaded, the ROS distribution and the rmw are ones
whose layouts are known), so that a caller can fall back to naming strangers only.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.metadata
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.subscription import Subscription
from rclpy.utilities import get_rmw_implementation_identifier

#: Bytes of a publisher gid (``RMW_GID_STORAGE_SIZE`` of Jazzy).
GID_SIZE = 16
#: Serialized bytes above which a message is dropped (and counted ``oversize``).
MAX_MESSAGE = 1 << 20
#: rmw implementations whose ``publisher_gid`` is the graph's ``endpoint_gid``.
KNOWN_RMW = frozenset(
    {"rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp", "rmw_cyclonedds_cpp", "rmw_connextdds"}
)

_RCL_RET_OK = 0
_RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401
_INITIAL_CAPACITY = 4096


class _Allocator(ctypes.Structure):
    """``rcutils_allocator_t``: four function pointers and a state pointer."""

    _fields_ = [
        ("allocate", ctypes.c_void_p),
        ("deallocate", ctypes.c_void_p),
        ("reallocate", ctypes.c_void_p),
        ("zero_allocate", ctypes.c_void_p),
        ("state", ctypes.c_void_p),
    ]


class _Serialized(ctypes.Structure):
    """``rcl_serialized_message_t`` (``rcutils_uint8_array_t``)."""

    _fields_ = [
        ("buffer", ctypes.c_void_p),
        ("buffer_length", ctypes.c_size_t),
        ("buffer_capacity", ctypes.c_size_t),
        ("allocator", _Allocator),
    ]


class _Gid(ctypes.Structure):
    """``rmw_gid_t`` of Jazzy: the implementation's identifier and 16 bytes."""

    _fields_ = [
        ("implementation_identifier", ctypes.c_void_p),
        ("data", ctypes.c_uint8 * GID_SIZE),
    ]


class _MessageInfo(ctypes.Structure):
    """``rmw_message_info_t`` of Jazzy."""

    _fields_ = [
        ("source_timestamp", ctypes.c_int64),
        ("received_timestamp", ctypes.c_int64),
        ("publication_sequence_number", ctypes.c_uint64),
        ("reception_sequence_number", ctypes.c_uint64),
        ("publisher_gid", _Gid),
        ("from_intra_process", ctypes.c_bool),
    ]


@dataclass(frozen=True)
class _Library:
    """The C functions a take needs, bound once per process."""

    take: Any
    array_init: Any
    array_fini: Any
    array_resize: Any
    default_allocator: Any
    reset_error: Any


def _open_library(name: str) -> ctypes.CDLL:
    """The already loaded ``name`` (never a second copy of a library rclpy uses)."""
    return ctypes.CDLL(name, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)


def _ros_distribution_is_jazzy() -> bool:
    """Whether the rclpy in use is Jazzy's (the struct layouts above are Jazzy's)."""
    if os.environ.get("ROS_DISTRO") == "jazzy":
        return True
    try:
        importlib.metadata.version("ros-jazzy-rclpy")
    except importlib.metadata.PackageNotFoundError:
        return "/jazzy/" in str(getattr(rclpy, "__file__", ""))
    return True


def _bind() -> _Library:
    """Load and declare the functions; raises ``OSError``/``AttributeError``/``RuntimeError``."""
    if not _ros_distribution_is_jazzy():
        raise RuntimeError("the message info layout is known for ROS 2 Jazzy only")
    if rclpy_implementation is None:  # imported: librcl is loaded
        raise RuntimeError("rclpy's C extension is not loaded")
    rmw = get_rmw_implementation_identifier()
    if rmw not in KNOWN_RMW:
        raise RuntimeError(f"publisher gids of {rmw} are not known to match the graph's")
    rcl = _open_library("librcl.so")
    rcutils = _open_library("librcutils.so")
    take = rcl.rcl_take_serialized_message
    take.argtypes = [
        ctypes.c_void_p,
        ctypes.POINTER(_Serialized),
        ctypes.POINTER(_MessageInfo),
        ctypes.c_void_p,
    ]
    take.restype = ctypes.c_int32
    init = rcutils.rcutils_uint8_array_init
    init.argtypes = [ctypes.POINTER(_Serialized), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
    init.restype = ctypes.c_int32
    fini = rcutils.rcutils_uint8_array_fini
    fini.argtypes = [ctypes.POINTER(_Serialized)]
    fini.restype = ctypes.c_int32
    resize = rcutils.rcutils_uint8_array_resize
    resize.argtypes = [ctypes.POINTER(_Serialized), ctypes.c_size_t]
    resize.restype = ctypes.c_int32
    allocator = rcutils.rcutils_get_default_allocator
    allocator.argtypes = []
    allocator.restype = _Allocator
    reset = rcutils.rcutils_reset_error
    reset.argtypes = []
    reset.restype = None
    return _Library(take, init, fini, resize, allocator, reset)


_lock = threading.Lock()
_state: dict[str, _Library | str] = {}


def library() -> _Library | None:
    """The bound functions, loaded on first use; ``None`` if they cannot be here."""
    with _lock:
        if "lib" not in _state and "problem" not in _state:
            try:
                _state["lib"] = _bind()
            except (OSError, AttributeError, RuntimeError, ImportError) as exc:
                _state["problem"] = f"{type(exc).__name__}: {exc}"[:300]
        lib = _state.get("lib")
    return lib if isinstance(lib, _Library) else None


def library_problem() -> str:
    """Why :func:`library` is ``None`` (empty when it is not)."""
    library()
    problem = _state.get("problem", "")
    return problem if isinstance(problem, str) else ""


def _forget_library() -> None:
    """Load again on next use (for tests that simulate a missing library)."""
    with _lock:
        _state.clear()


class SourcedTake:
    """Serialized messages of a raw subscription, each with its publisher's gid.

    ``available`` is False (and :attr:`problem` says why) when the functions cannot
    be bound here; :meth:`take` then takes nothing, and the caller falls back to an
    ordinary subscription and graph-only naming. A message of more than ``max_size``
    serialized bytes is taken, dropped and counted (:attr:`oversize`).
    The take buffer is freed by :meth:`close` (or when this object goes).
    """

    def __init__(self, subscription: Subscription, max_size: int = MAX_MESSAGE) -> None:
        self.subscription = subscription
        self.max_size = max(1, int(max_size))
        #: messages dropped for their size, messages taken, failed takes (since creation)
        self.oversize = 0
        self.taken = 0
        self.errors = 0
        self._take_lock = threading.Lock()
        self._lib = library()
        self.problem = library_problem() if self._lib is None else ""
        if self._lib is not None and not subscription.raw:
            self._lib, self.problem = None, "the subscription is not raw"
        self._buffer: _Serialized | None = None
        self._info = info = _MessageInfo()
        # views into the info the middleware writes: read without building structs
        gid_at = _MessageInfo.publisher_gid.offset
        self._gid_view = (ctypes.c_uint8 * GID_SIZE).from_buffer(info, gid_at + _Gid.data.offset)
        self._impl_view = ctypes.c_void_p.from_buffer(
            info, gid_at + _Gid.implementation_identifier.offset
        )
        self._intra_view = ctypes.c_bool.from_buffer(info, _MessageInfo.from_intra_process.offset)
        if self._lib is not None:
            buffer = _Serialized()
            allocator = self._lib.default_allocator()
            if self._lib.array_init(
                ctypes.byref(buffer), _INITIAL_CAPACITY, ctypes.byref(allocator)
            ):
                self._lib.reset_error()
                self._lib, self.problem = None, "cannot allocate the take buffer"
            else:
                self._buffer = buffer

    @property
    def available(self) -> bool:
        """Whether messages can be taken with their gids here."""
        return self._lib is not None and self._buffer is not None

    def take(
        self, limit: int, keep: Callable[[bytes | None], bool] | None = None
    ) -> list[tuple[bytes, bytes | None]]:
        """Up to ``limit`` messages, oldest first, as ``(serialized, gid)``.

        ``keep(gid)`` (when given) is asked about each message within the size bound;
        the bytes of a message it refuses are not copied. ``gid`` is ``None`` when the
        middleware gave none.
        """
        out: list[tuple[bytes, bytes | None]] = []
        lib, buffer = self._lib, self._buffer
        if lib is None or buffer is None or limit <= 0:
            return out
        take_message, max_size = lib.take, self.max_size
        buffer_ref, info_ref = ctypes.byref(buffer), ctypes.byref(self._info)
        gid_view, impl_view, intra_view = self._gid_view, self._impl_view, self._intra_view
        string_at = ctypes.string_at
        with self._take_lock:
            try:
                with self.subscription.handle:
                    pointer = ctypes.c_void_p(self.subscription.handle.pointer)
                    for _ in range(int(limit)):
                        rc = take_message(pointer, buffer_ref, info_ref, None)
                        if rc != _RCL_RET_OK:
                            if rc != _RCL_RET_SUBSCRIPTION_TAKE_FAILED:
                                self.errors += 1
                                lib.reset_error()
                            break
                        self.taken += 1
                        length = buffer.buffer_length
                        if length > max_size:
                            self.oversize += 1
                            self._shrink(lib, buffer)
                            continue
                        gid = bytes(gid_view) if impl_view.value and not intra_view.value else None
                        if keep is None or keep(gid):
                            out.append((string_at(buffer.buffer, length), gid))
            except InvalidHandle:
                self.errors += 1
        return out

    def _shrink(self, lib: _Library, buffer: _Serialized) -> None:
        """Give back the memory a large message made the middleware allocate."""
        if buffer.buffer_capacity > max(self.max_size, _INITIAL_CAPACITY) and lib.array_resize(
            ctypes.byref(buffer), _INITIAL_CAPACITY
        ):
            lib.reset_error()

    def close(self) -> None:
        """Free the take buffer; nothing is taken after this."""
        with self._take_lock:
            buffer, self._buffer = self._buffer, None
            if (
                buffer is not None
                and self._lib is not None
                and self._lib.array_fini(ctypes.byref(buffer))
            ):
                self._lib.reset_error()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()
