"""The loop's iceoryx2 services from Python, opened exactly as `asv_ipc::Session` opens them.

One concern: the run's iceoryx2 node under its prefix and private root, and typed ports on
the services of `samples` (names, QoS and the payload-version attribute all come from the
generated module, so they cannot drift from the Rust side).

Waiting: a `Receiver` pairs a subscriber with the service's event listener, as the Rust one
does. It polls the subscriber, drains the listener, polls once more (a sample published in
between is seen), and only then blocks, in an iceoryx2 `WaitSet` on the listener. The binding
exposes no listener descriptor to `ppoll` on, and the WaitSet's timeout is rounded up to whole
milliseconds: a wake-up by the publisher's notification is immediate (about 35 µs here), only a
timeout is coarse, and every timeout on the tick path is a heartbeat slice or a watchdog.
"""

import ctypes
import os
import stat
import time

import iceoryx2 as iox2

from . import samples

# iceoryx2's defaults, restated because restarts rely on them (as in `asv_ipc::session`).
_SERVICE_TYPE = iox2.ServiceType.Ipc


class IpcError(Exception):
    """An iceoryx2 operation failed (the process exits 1)."""


def monotonic_ns():
    """CLOCK_MONOTONIC in ns: the clock of every timestamp in the samples."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def iceoryx2_root():
    """This user's private iceoryx2 root, `/dev/shm/ix2-<uid>/` (as `asv_ipc::iceoryx2_root`)."""
    return f"/dev/shm/ix2-{os.geteuid()}/"


def normalize_prefix(prefix):
    """The run prefix as iceoryx2 gets it: checked, with a trailing `_`."""
    ok = prefix and all(c.isascii() and (c.isalnum() or c in "_-") for c in prefix)
    if not ok:
        raise ValueError(
            f"--prefix `{prefix}`: only ASCII letters, digits, '_' and '-' are allowed"
        )
    p = prefix if prefix.endswith("_") else prefix + "_"
    if len(p) > 36:
        raise ValueError(f"--prefix `{prefix}`: longer than 36 characters")
    return p


def _check_private_dir(path):
    """The root must exist already (the supervisor made it), be ours and closed to others;
    never follows a symlink (looked at without its trailing `/`, which makes lstat follow
    one)."""
    st = os.lstat(path.rstrip("/") or "/")
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise IpcError(f"{path}: not a directory")
    if st.st_uid != os.geteuid():
        raise IpcError(f"{path}: belongs to uid {st.st_uid}, not to us")
    if st.st_mode & 0o077:
        raise IpcError(f"{path}: open to group or others (mode {st.st_mode & 0o7777:o})")


def _tighten_node_dirs(root):
    """iceoryx2 makes each node's folder 0750; close ours (as the Rust session does)."""
    nodes = os.path.join(root, "nodes")
    try:
        entries = os.listdir(nodes)
    except FileNotFoundError:
        return
    for e in entries:
        p = os.path.join(nodes, e)
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            continue
        if stat.S_ISDIR(st.st_mode) and st.st_uid == os.geteuid() and st.st_mode & 0o077:
            try:
                os.chmod(p, 0o700, follow_symlinks=False)
            except (NotImplementedError, OSError):
                pass


class Session:
    """This process's membership in a run: an iceoryx2 node named `node_name` under the
    run's prefix, with every setting made in code (no config file can change it)."""

    def __init__(self, prefix, node_name):
        self.t_join_ns = monotonic_ns()
        self.prefix = normalize_prefix(prefix)
        root = iceoryx2_root()
        _check_private_dir(root)
        config = iox2.config.default()
        config.global_cfg.prefix = iox2.FileName.new(self.prefix)
        config.global_cfg.root_path = iox2.Path.new(root)
        try:
            self.node = (
                iox2.NodeBuilder.new()
                .name(iox2.NodeName.new(node_name))
                .config(config)
                .signal_handling_mode(iox2.SignalHandlingMode.HandleTerminationRequests)
                .create(_SERVICE_TYPE)
            )
        except Exception as e:  # the binding raises its own exception types
            raise IpcError(f"creating node {node_name} under {self.prefix}: {e!r}") from e
        _tighten_node_dirs(root)
        self.t_node_ns = monotonic_ns()
        self._verifier = (
            iox2.AttributeVerifier.new().require(
                iox2.AttributeKey.new(samples.VERSION_KEY),
                iox2.AttributeValue.new(str(samples.PAYLOAD_VERSION)),
            )
        )

    def _retry(self, what, attempt):
        """Open-or-create is not atomic across processes: a service another process is
        creating at this moment looks half made; retry for up to a second."""
        give_up = time.monotonic() + 1.0
        pause = 0.0002
        while True:
            try:
                return attempt()
            except Exception as e:
                if time.monotonic() >= give_up:
                    raise IpcError(f"opening {what}: {e!r}") from e
                time.sleep(pause)
                pause = min(pause * 2, 0.05)

    def _pubsub(self, spec, payload):
        def attempt():
            return (
                self.node.service_builder(iox2.ServiceName.new(spec.name))
                .publish_subscribe(payload)
                .enable_safe_overflow(True)
                .subscriber_max_buffer_size(spec.subscriber_max_buffer_size)
                .subscriber_max_borrowed_samples(2)
                .history_size(spec.history_size)
                .max_publishers(spec.max_publishers)
                .max_subscribers(spec.max_subscribers)
                .max_nodes(spec.max_nodes)
                .open_or_create_with_attributes(self._verifier)
            )

        return self._retry(spec.name, attempt)

    def _event(self, spec):
        def attempt():
            return (
                self.node.service_builder(iox2.ServiceName.new(spec.event_name))
                .event()
                .max_notifiers(spec.max_publishers * 2)
                .max_listeners(spec.max_subscribers * 2)
                .max_nodes(spec.max_nodes)
                .open_or_create_with_attributes(self._verifier)
            )

        return self._retry(spec.event_name, attempt)

    def sender(self, spec, payload):
        """A publisher of `payload` on `spec`, with its notifier."""
        return Sender(spec, payload, self._pubsub(spec, payload), self._event(spec))

    def receiver(self, spec, payload, buffer_size=None, history=0):
        """A subscriber of `payload` on `spec` with its listener (`buffer_size` None: the
        service default; `history`: samples published before it connected)."""
        return Receiver(
            spec, payload, self._pubsub(spec, payload), self._event(spec), buffer_size, history
        )

    def poller(self, spec, payload, buffer_size, history=0):
        """A subscriber without a listener (never waited on, only drained)."""
        return Poller(spec, payload, self._pubsub(spec, payload), buffer_size, history)

    def close(self):
        """Drops the node (close its ports first): the binding has no explicit release for a
        node, so the last reference goes and the node is removed with it."""
        self.node = None
        self._verifier = None


def _subscriber(spec, factory, buffer_size, history):
    buffer = buffer_size if buffer_size is not None else spec.default_buffer_size
    buffer = max(1, min(buffer, spec.subscriber_max_buffer_size))
    return (
        factory.subscriber_builder()
        .buffer_size(buffer)
        .history_request(min(history, spec.history_size))
        .create()
    )


class Sender:
    """Publishes samples and wakes the service's receivers. Never blocks (safe overflow)."""

    def __init__(self, spec, payload, pubsub, event):
        self.spec = spec
        self.payload = payload
        self.publisher = pubsub.publisher_builder().max_loaned_samples(2).create()
        self.notifier = event.notifier_builder().create()

    def send(self, value):
        """Publishes a copy of `value` (a `payload` structure) and notifies."""
        self.publisher.send_copy(value)
        self.notifier.notify()

    def update_connections(self):
        self.publisher.update_connections()

    def close(self):
        self.publisher.delete()
        self.notifier.delete()


class Poller:
    """A subscriber that is only drained."""

    def __init__(self, spec, payload, pubsub, buffer_size, history):
        self.spec = spec
        self.payload = payload
        self.size = ctypes.sizeof(payload)
        self.subscriber = _subscriber(spec, pubsub, buffer_size, history)

    def try_recv(self):
        """The oldest buffered sample as a `payload` structure (a copy), or None."""
        s = self.subscriber.receive()
        if s is None:
            return None
        # One copy out of shared memory; the binding's typed `payload()` goes through
        # `typing` and a pointer cast, three times the cost (4.3 against 1.3 µs here).
        copy = self.payload()
        ctypes.memmove(ctypes.addressof(copy), s.payload_ptr, self.size)
        s.delete()
        return copy

    def drain(self):
        """Every buffered sample, oldest first."""
        out = []
        while True:
            v = self.try_recv()
            if v is None:
                return out
            out.append(v)

    def close(self):
        self.subscriber.delete()


class Receiver(Poller):
    """A subscriber and the service's listener: waits without spinning."""

    def __init__(self, spec, payload, pubsub, event, buffer_size, history):
        super().__init__(spec, payload, pubsub, buffer_size, history)
        self.listener = event.listener_builder().create()
        self.waitset = iox2.WaitSetBuilder.new().create(_SERVICE_TYPE)
        self._guard = self.waitset.attach_notification(self.listener)

    def recv(self, spin_until_ns, deadline_ns, terminated=None):
        """The next sample: polls until `spin_until_ns` (yielding the CPU between looks),
        then blocks until `deadline_ns`; None once it has passed (or on a signal)."""
        while True:
            v = self.try_recv()
            if v is not None:
                return v
            now = monotonic_ns()
            if now >= spin_until_ns or now >= deadline_ns:
                break
            os.sched_yield()
        while True:
            v = self.try_recv()
            if v is not None:
                return v
            # Re-arm the listener, then look once more: a sample sent before the drain is
            # seen now, one sent after it notifies the listener we are about to wait on.
            self.listener.try_wait()
            v = self.try_recv()
            if v is not None:
                return v
            now = monotonic_ns()
            if now >= deadline_ns or (terminated is not None and terminated()):
                return None
            left = deadline_ns - now
            _, result = self.waitset.wait_and_process_with_timeout(
                iox2.Duration.from_nanos(left)
            )
            if result in (
                iox2.WaitSetRunResult.TerminationRequest,
                iox2.WaitSetRunResult.Interrupt,
            ):
                _signals.requested = True

    def close(self):
        self._guard.delete()
        self.waitset.delete()
        self.listener.delete()
        super().close()


class _Signals:
    """SIGINT/SIGTERM seen (iceoryx2's handler or Python's)."""

    requested = False


_signals = _Signals()
