"""The recorder's logic without ROS: which bag a message goes to, what to fetch, when to close.

:class:`Recording` is a state machine fed with events by the recorder node (or a test):

- :meth:`Recording.message`: a report or result taken from DDS, as CDR bytes. The first message
  of a new run id opens the run (its bag is opened at the first write); a report already held is
  a duplicate; a message of a run closed less than ``CLOSED_MEMORY`` seconds ago is dropped
  (one warning per run).
- :meth:`Recording.tick`: the timer. During a run it asks the optimiser's archive every
  ``FILL_SECONDS`` for the reports missing below the highest one received (a gap); once the
  run's topics have been quiet for ``close_timeout`` after its result, or for ``idle_timeout``
  without a result, it fetches what is still missing and then closes the bag. That fetch, when
  it gets no reply within ``fetch_timeout``, closes the bag as it is; a gap's fetch during the
  run that gets none is asked again (the optimiser may be out of reach for a while: a cut
  network link), the bag staying open.
- :meth:`Recording.fetched` / :meth:`Recording.fetch_failed`: the archive's reply to a
  :class:`FetchRequest` the machine made through :meth:`Ports.fetch`.
- :meth:`Recording.close`: shutdown; every open bag is closed without fetching.

A display of a run's best design (``DISPLAY_TYPES``: markers, joint states) has no run id: it
goes to the run open on the same node (the topic's namespace) that began at or before the
display's stamp; one that comes before any such run is held (the last per topic) until a run of
its node begins, and dropped if it is older than that run (a transient-local copy of an earlier
run's display). A run that has displays closes at the earliest ``DISPLAY_GRACE`` seconds after
its result (the last display is published just before the result, on another topic).

A bag closes once it holds the result and every report the run published. Writes go to a
:class:`BagWriter` (a journal, see balancing_ros.bag.writer); a write the disk refuses is counted
and costs one error per run, a bag that cannot be opened is retried every ``RETRY_SECONDS``, and
a bag that cannot be built keeps its journal and is built again every ``RETRY_SECONDS``. The
counts go into the bag's ``custom_data`` and the log's closing lines.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from balancing_ros.bag.cdr import scan
from balancing_ros.bag.reader import list_runs
from balancing_ros.bag.types import DISPLAY_TYPES, GENERATION_TYPE, RESULT_TYPE
from balancing_ros.bag.writer import (
    MISSING_KEY,
    NO_RESULT_KEY,
    PUBLISHED_KEY,
    RECORDED_KEY,
    RECOVERED_KEY,
    RunBag,
    custom_data,
)

ARCHIVE_SERVICE = "get_reports"  # the optimiser's service next to its topics
RETRY_SECONDS = 1.0  # between attempts to open a bag or build one after a write error
FILL_SECONDS = 1.0  # during a run, fetch reports missing below the highest one this often
CLOSED_MEMORY = 30.0  # seconds a closed run's late messages (DDS repairs) are dropped
DISPLAY_GRACE = 0.5  # seconds after its result a run with displays stays open for the last one


class BagWriter(Protocol):
    """One run's bag while it is written (RunBag, or a test's in-memory stand-in)."""

    path: Path
    journal_path: Path
    messages: int

    @property
    def closed(self) -> bool: ...

    def write(self, topic: str, msgtype: str, qos: list[Any], timestamp: int, data: bytes) -> None:
        """Append one message; OSError when the disk refuses it."""

    def note(self, **facts: Any) -> None:
        """Facts for the bag's custom_data; OSError when the disk refuses them."""

    def close(self) -> Path | None:
        """Build the bag; OSError or ValueError when it cannot be built (the journal stays)."""


class Storage(Protocol):
    """Where bags go."""

    folder: Path

    def open(self, run_id: str) -> BagWriter:
        """A new bag for the run; OSError when none can be opened (a full disk)."""

    def recorded_before(self, run_id: str) -> bool:
        """A bag of this run, closed after its result, is in the folder already."""


@dataclass(frozen=True)
class FetchRequest:
    """A call of the optimiser's ``~/get_reports``: the run's reports not in ``have``.

    below: only generations below this one (0: all, the end-of-run fetch); token: names the
    call in the reply.
    """

    service: str
    run_id: str
    have: list[int]
    below: int
    token: int


@dataclass(frozen=True)
class FetchedReport:
    """One report of an archive reply: its run id, generation, header stamp (ns) and CDR bytes."""

    run_id: str
    generation: int
    stamp: int
    data: bytes


@dataclass(frozen=True)
class Reply:
    """The archive's reply (GetReports.Response without ROS)."""

    success: bool
    message: str = ""
    reports: Sequence[FetchedReport] = ()
    published: int = 0
    remaining: int = 0
    finished: bool = False


class Ports(Protocol):
    """What the machine asks of the world around it (the node's graph, clients and logger)."""

    def offered_qos(self, topic: str, msgtype: str) -> list[Any]:
        """The QoS profiles the topic's publishers offer (as the bag stores them)."""

    def fetch(self, request: FetchRequest) -> bool:
        """Start the call; False when the service is not available (then no reply follows)."""

    def log(self, level: str, text: str) -> None:
        """level: "info", "warn" or "error"."""


@dataclass(frozen=True)
class RecordingSettings:
    """close_timeout, idle_timeout (0: never), fetch_timeout: seconds; generation_topics: the
    recorded generation topics (resolved names; the first names the archive of a run whose
    reports never came)."""

    close_timeout: float = 5.0
    idle_timeout: float = 0.0
    fetch_timeout: float = 10.0
    generation_topics: tuple[str, ...] = ()


@dataclass
class OpenRun:
    """A run being recorded: its bag (None while it cannot be opened) and what it holds."""

    run_id: str
    bag: BagWriter | None
    last_seen: float
    namespace: str = ""  # of the topic of its first message: the node that runs it
    first_stamp: int = 0  # ns, of its first message
    displays: int = 0  # display messages written
    generation_topic: str | None = None
    qos: dict[str, list[Any]] = field(default_factory=dict)
    have: set[int] = field(default_factory=set)  # generation numbers in the journal
    duplicates: int = 0
    result: tuple[int, int] | None = None  # (reports_published, generations) of the RunResult
    result_at: float = 0.0
    pending_result: tuple[str, int, bytes] | None = None  # (topic, stamp, data) not yet written
    recovered: int = 0
    archive_published: int | None = None  # what the optimiser's archive said the run published
    fetch: FetchRequest | None = None  # the GetReports call going on
    fetch_deadline: float = 0.0
    fetch_why: str = ""  # why the bag is closed after the end-of-run fetch
    fill_at: float | None = None  # when to fetch next, during the run, what is missing below
    top: int = -1  # the highest generation received
    retry_at: float = 0.0
    faulted: bool = False  # an error was logged for this run already
    close_at: float | None = None  # when to try again to build a bag that could not be built
    close_why: str = ""
    unwritten: int = 0  # reports that could not be written (full disk)

    @property
    def expected(self) -> int | None:
        """Reports the run published, when known (from its result or the optimiser's archive)."""
        if self.result is not None and (self.result[0] or self.result[1] == 0):
            return self.result[0]
        return self.archive_published


class BagFolder:
    """Storage in a folder: RunBags of one storage plugin, synced every ``sync_every`` messages."""

    def __init__(self, folder: Path, storage: str, sync_every: int) -> None:
        self.folder = folder
        self.storage = storage
        self.sync_every = sync_every

    def open(self, run_id: str) -> BagWriter:
        return RunBag(self.folder, run_id, self.storage, self.sync_every)

    def recorded_before(self, run_id: str) -> bool:
        return any(
            rid == run_id and MISSING_KEY in custom_data(bag) for bag, rid in list_runs(self.folder)
        )


class Recording:
    """Every run seen on the recorded topics, each to its own bag."""

    def __init__(
        self,
        settings: RecordingSettings,
        storage: Storage,
        ports: Ports,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.settings = settings
        self.storage = storage
        self.ports = ports
        self.clock = clock
        self.runs: dict[str, OpenRun] = {}
        self._closed: dict[str, float] = {}  # recently closed runs and when
        self._late_counts: dict[str, int] = {}
        self._held: dict[str, tuple[str, bytes, int]] = {}  # topic -> a display before its run
        self._tokens = 0

    # Messages ----------------------------------------------------------------------------

    def message(self, topic: str, msgtype: str, data: bytes, stamp: int) -> None:
        """Record a report or result (CDR bytes) published at ``stamp`` (ns); a message that
        cannot be read is logged and dropped."""
        try:
            self._record(topic, msgtype, data, stamp)
        except Exception as exc:  # a malformed message must not stop the recorder
            self.ports.log("error", f"cannot record a message on {topic}: {exc}")

    def _record(self, topic: str, msgtype: str, data: bytes, stamp: int) -> None:
        now = self.clock()
        if msgtype in DISPLAY_TYPES:
            self._display(topic, msgtype, data, stamp)
            return
        if msgtype not in (GENERATION_TYPE, RESULT_TYPE):
            raise ValueError(f"not a report, result or display: {msgtype}")
        _, fields = scan(data, msgtype)
        run_id = str(fields["run_id"])
        run = self.runs.get(run_id)
        if run is None and run_id in self._closed:
            self._late(run_id)
            return
        if run is None:
            if msgtype == RESULT_TYPE and self.storage.recorded_before(run_id):
                return  # a transient-local copy of a result whose run has its bag already
            run = self.runs[run_id] = OpenRun(run_id, None, now, namespace_of(topic), stamp)
            if msgtype == GENERATION_TYPE and self.settings.generation_topics:
                run.fill_at = now + FILL_SECONDS
        run.last_seen = now
        if msgtype == GENERATION_TYPE:
            run.generation_topic = topic
            generation = int(fields["generation"])
            if generation in run.have:
                run.duplicates += 1
            elif self._write(run, topic, msgtype, stamp, data):
                run.have.add(generation)
                run.top = max(run.top, generation)
            else:
                run.unwritten += 1
        elif run.result is None:
            run.result = (int(fields["reports_published"]), int(fields["generations"]))
            run.result_at = now
            run.pending_result = (topic, stamp, bytes(data))
            self._write_result(run)
        self._release_held(run)
        self._record_done(run)

    def _display(self, topic: str, msgtype: str, data: bytes, stamp: int) -> None:
        """A display: into the latest run of its node begun by ``stamp``, or held."""
        space = namespace_of(topic)
        runs = [
            r
            for r in self.runs.values()
            if r.namespace == space and r.first_stamp <= stamp and r.close_at is None
        ]
        if not runs:
            self._held[topic] = (msgtype, bytes(data), stamp)
            return
        self._write_display(max(runs, key=lambda r: r.first_stamp), topic, msgtype, data, stamp)

    def _write_display(
        self, run: OpenRun, topic: str, msgtype: str, data: bytes, stamp: int
    ) -> None:
        if self._write(run, topic, msgtype, stamp, data):
            run.displays += 1

    def _release_held(self, run: OpenRun) -> None:
        """Write the displays of the run's node held until it began; drop older ones."""
        for topic, (msgtype, data, stamp) in list(self._held.items()):
            if namespace_of(topic) == run.namespace:
                del self._held[topic]
                if stamp >= run.first_stamp:
                    self._write_display(run, topic, msgtype, data, stamp)

    def _record_done(self, run: OpenRun) -> None:
        """Close the run's bag once it holds its result and every report the run published
        (with displays, no sooner than DISPLAY_GRACE after the result)."""
        if run.displays and self.clock() - run.result_at < DISPLAY_GRACE:
            return
        if run.result is not None and run.fetch is None:
            expected = run.expected
            if expected is not None and len(run.have) >= expected and not run.pending_result:
                self._close_run(run.run_id)

    def _write(self, run: OpenRun, topic: str, msgtype: str, stamp: int, data: bytes) -> bool:
        """Append to the run's journal; False (one error per run) when the disk refuses it."""
        if run.bag is None and not self._open_bag(run):
            return False  # no bag yet (full disk)
        bag = run.bag
        assert bag is not None  # opened above
        if bag.closed:
            return False  # one being built
        qos = run.qos.get(topic)
        if qos is None:
            qos = run.qos[topic] = self.ports.offered_qos(topic, msgtype)
        try:
            bag.write(topic, msgtype, qos, stamp, data)
        except OSError as exc:
            self._fault(run, f"cannot write to {bag.journal_path}: {exc.strerror or exc}")
            return False
        return True

    def _write_result(self, run: OpenRun) -> None:
        if run.pending_result is not None:
            topic, stamp, data = run.pending_result
            if self._write(run, topic, RESULT_TYPE, stamp, data):
                run.pending_result = None

    def _open_bag(self, run: OpenRun) -> bool:
        now = self.clock()
        if now < run.retry_at:
            return False
        try:
            run.bag = self.storage.open(run.run_id)
        except OSError as exc:
            run.retry_at = now + RETRY_SECONDS
            folder = self.storage.folder
            self._fault(run, f"cannot open a bag in {folder}: {exc.strerror or exc}")
            return False
        resumed = " (resumed)" if run.faulted else ""
        self.ports.log("info", f"run {run.run_id!r}: recording to {run.bag.path}{resumed}")
        return True

    def _late(self, run_id: str) -> None:
        """A message of a run whose bag is closed already (DDS repaired it late): dropped."""
        count = self._late_counts[run_id] = self._late_counts.get(run_id, 0) + 1
        if count == 1:
            self.ports.log("warn", f"run {run_id!r}: messages after its bag was closed are dropped")

    def _fault(self, run: OpenRun, text: str) -> None:
        if not run.faulted:
            run.faulted = True
            self.ports.log("error", f"run {run.run_id!r}: {text}; retrying")

    # The timer ---------------------------------------------------------------------------

    def tick(self) -> None:
        """Fetch, close and retry what is due (called every fraction of a second)."""
        now = self.clock()
        for run_id, run in list(self.runs.items()):
            try:
                self._check_run(run_id, run, now)
            except Exception as exc:  # the timer must keep running whatever a bag does
                self.ports.log("error", f"run {run_id!r}: {type(exc).__name__}: {exc}; dropped")
                self.runs.pop(run_id, None)

    def _check_run(self, run_id: str, run: OpenRun, now: float) -> None:
        if run.close_at is not None:
            if now >= run.close_at:
                self._close_run(run_id, run.close_why)
            return
        if run.fetch is not None:
            if now > run.fetch_deadline:
                early = run.fetch.below > 0
                run.fetch = None
                if not early:  # during the run the optimiser may be out of reach for a while
                    self._close_run(run_id, "the optimiser did not answer ~/get_reports")
            return
        if run.pending_result is not None:
            self._write_result(run)
        if run.result is not None and run.displays:
            self._record_done(run)  # closes once DISPLAY_GRACE has passed
            if run_id not in self.runs:
                return
        if run.fill_at is not None and now >= run.fill_at and run.result is None:
            # DDS delivers a topic in order: a report below the highest one received that is
            # not here was lost (or came before the recorder joined); fetch it now, so that the
            # journal stays an unbroken prefix of the run even if the recorder is killed
            run.fill_at = now + FILL_SECONDS
            if run.top > 0 and len(run.have) <= run.top:
                self._fetch(run, run.top, "")
            return
        idle = self.settings.idle_timeout
        if run.result is not None:
            if now - max(run.last_seen, run.result_at) >= self.settings.close_timeout:
                self._complete(run)
        elif idle > 0 and now - run.last_seen > idle:
            self._complete(run, f"no message for {idle:g} s")

    # Fetching from the optimiser's archive ----------------------------------------------

    def _complete(self, run: OpenRun, why: str = "") -> None:
        """Fetch the reports the run's bag lacks from the optimiser, then close the bag."""
        expected = run.expected
        if expected is not None and len(run.have) >= expected:
            self._close_run(run.run_id, why)
            return
        if not self._fetch(run, 0, why):
            service = self.service_of(run)
            where = f"{service} is not available" if service else "no generation topic"
            self._close_run(run.run_id, "; ".join(filter(None, [why, where])))

    def service_of(self, run: OpenRun) -> str | None:
        """The archive service beside the run's generation topic (None: no generation topic)."""
        topic = run.generation_topic
        if topic is None and self.settings.generation_topics:
            topic = self.settings.generation_topics[0]
        return f"{topic.rsplit('/', 1)[0]}/{ARCHIVE_SERVICE}" if topic else None

    def _fetch(self, run: OpenRun, below: int, why: str) -> bool:
        """Ask the optimiser for the run's reports the bag lacks; False when it is not there."""
        service = self.service_of(run)
        if service is None:
            return False
        self._tokens += 1
        request = FetchRequest(service, run.run_id, sorted(run.have), below, self._tokens)
        if not self.ports.fetch(request):
            return False
        run.fetch, run.fetch_why = request, why
        run.fetch_deadline = self.clock() + self.settings.fetch_timeout
        return True

    def _awaiting(self, token: int) -> OpenRun | None:
        """The run whose fetch the reply answers (None: closed or timed out meanwhile)."""
        for run in self.runs.values():
            if run.fetch is not None and run.fetch.token == token:
                return run
        return None

    def fetch_failed(self, token: int, text: str) -> None:
        """The call of request ``token`` failed (text: why)."""
        run = self._awaiting(token)
        if run is None or run.fetch is None:
            return
        early = run.fetch.below > 0
        run.fetch = None
        if not early:
            self._close_run(run.run_id, text)

    def fetched(self, token: int, reply: Reply) -> None:
        """The archive's reply to request ``token``."""
        run = self._awaiting(token)
        if run is None or run.fetch is None:
            return
        below, why = run.fetch.below, run.fetch_why
        if not reply.success:
            self.fetch_failed(token, reply.message)
            return
        run.fetch = None
        early = below > 0
        run.archive_published = int(reply.published)
        topic = run.generation_topic or self.settings.generation_topics[0]
        added = 0
        for report in reply.reports:
            if report.generation in run.have or report.run_id != run.run_id:
                continue
            if self._write(run, topic, GENERATION_TYPE, report.stamp, report.data):
                run.have.add(report.generation)
                run.recovered += 1
                added += 1
        if reply.remaining and added:
            if not self._fetch(run, below, why) and not early:
                self._close_run(run.run_id, why)
        elif early:
            self._record_done(run)
        elif not reply.finished and run.result is None:
            run.last_seen = self.clock()  # the run goes on: look again later
        else:
            self._close_run(run.run_id, why or reply.message)

    # Closing -----------------------------------------------------------------------------

    def close(self, why: str = "recorder stopped") -> None:
        """Close every open bag (at shutdown; nothing is fetched then)."""
        for run_id in list(self.runs):
            self._close_run(run_id, why)

    def _close_run(self, run_id: str, why: str = "") -> None:
        """Write the run's counts and build its bag; on a write error (a full disk) the run
        stays, its journal kept, and the bag is built on a later tick."""
        run = self.runs.pop(run_id)
        run.close_at, run.close_why = None, why
        now = self.clock()
        self._closed[run_id] = now
        for old, when in list(self._closed.items()):
            if now - when > CLOSED_MEMORY:
                del self._closed[old]
                self._late_counts.pop(old, None)
        expected = run.expected
        facts: dict[str, object] = {RECORDED_KEY: len(run.have)}
        if expected is not None:
            facts[PUBLISHED_KEY] = expected
            facts[MISSING_KEY] = max(0, expected - len(run.have))
        if run.recovered:
            facts[RECOVERED_KEY] = run.recovered
        if run.result is None:
            facts[NO_RESULT_KEY] = "true"
        missing = facts.get(MISSING_KEY)
        note = f" ({why})" if why else ""
        if run.bag is None and run.pending_result is not None:
            run.retry_at = 0.0
            self._write_result(run)  # space may have come back since the last attempt
        if run.bag is None:
            lost = run.unwritten + (run.pending_result is not None)
            self._loss(run, f"nothing recorded, {lost} messages lost{note}")
            return
        try:
            if not run.bag.closed:
                self._write_result(run)
                if run.pending_result is not None:
                    raise OSError("the result could not be written")
                run.bag.note(**facts)
            path = run.bag.close()
        except (OSError, ValueError) as exc:
            self._closed.pop(run_id, None)
            self.runs[run_id] = run
            run.close_at = self.clock() + RETRY_SECONDS
            self._fault(
                run,
                f"cannot write the bag ({exc}); the journal {run.bag.journal_path} stays "
                "(balancing-recorder --recover makes it a bag)",
            )
            return
        recovered = f", {run.recovered} recovered from the optimiser" if run.recovered else ""
        if missing:
            self._loss(run, f"{path}: {missing} of {expected} reports missing{note}")
        elif expected is None and run.result is None:
            self._loss(run, f"{path}: closed without its result{note}")
        self.ports.log(
            "info",
            f"run {run_id!r}: closed {path} with {run.bag.messages} messages{recovered}{note}",
        )

    def _loss(self, run: OpenRun, text: str) -> None:
        """Report a loss: an error, or a warning when the run's error was logged already."""
        self.ports.log("warn" if run.faulted else "error", f"run {run.run_id!r}: {text}")
        run.faulted = True


def namespace_of(topic: str) -> str:
    """The node part of a topic name (``/opt`` of ``/opt/result``)."""
    return topic.rstrip("/").rsplit("/", 1)[0]
