"""The vehicle side of the MAVLink mission microservice: upload, partial write, download, clear, set current.

A state machine without sockets or clocks of its own: the link hands it each decoded message
with the peer it came from (`handle`), calls `update` for the timers while `transfer_in_progress`
(there are none otherwise; the vehicle calls it on every receive tick, 250 Hz), and gives it a
`send(message, target)` to answer with. The `now_us` of both is the clock the timers run on: the
vehicle passes its wall clock, because a GCS retries and gives up on its own wall clock whatever
the speed of simulated time. `target` is whatever hashable
the link uses to name a peer (e.g. ("udp", addr)); BROADCAST (None) means every peer. The
sender's MAVLink ids are read from the message header (`get_srcSystem` / `get_srcComponent`),
which pymavlink's decoder fills from the wire, so the ids we answer cannot disagree with the
packet; every answer is addressed to them. Spec: mavlink-devguide services/mission.md.

Timing (integer microseconds, constructor arguments):
- RETRY_INTERVAL_US = 250 ms: an upload request not answered is sent again. The devguide's
  value for mission items; under MAVSDK's 0.5 s client timeout, so after a lost request we
  re-request before the client starts resending on its own; QGC uses 250 ms too.
- TRANSFER_TIMEOUT_US = 5 s: an upload with no progress (no accepted item) for that long is
  abandoned with MISSION_ACK(OPERATION_CANCELLED) and a STATUSTEXT; a download session with no
  request for that long is forgotten. PX4's protocol timeout (MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT);
  20 re-requests, four times the spec's retry budget of 5, so only a peer that has gone is given up.
  Progress, not traffic, resets it: a peer sending only wrong items is given up on too.

Decisions where the spec, PX4 and ArduPilot differ (spec = devguide, "Errors" and "Timeouts and Retries"):
- Upload is staged and committed only when the last item arrives and passes `check_item`;
  any error ACK ends the transfer and leaves the old plan untouched (spec: "restore the mission
  to its previous state"; PX4 does this, ArduPilot does not). A partial write is stored as
  ArduPilot stores it ("Partial writes" below).
- Out-of-sequence item during an upload: MISSION_ACK(MAV_MISSION_INVALID_SEQUENCE) at once, as
  ArduPilot sends, and the transfer goes on: the item is dropped and the expected one requested
  again at once (spec: "the out-of-sequence item is dropped", "the expected item should be
  re-requested"; PX4 re-requests too, without the ACK); it is no progress, so the timeouts run
  on unchanged. A client that ends its upload on any error ACK stops there (MAVSDK reports
  InvalidSequence), as it would against ArduPilot; one that answers the new request carries on.
  Except a duplicate of the item just accepted (seq one behind the expected): no error and no
  answer. It is what the normal retry traffic produces (our 250 ms re-request crossing a late
  item, a router delivering a packet twice, a GCS resending after it missed our next request),
  none of it a mistake of the client: PX4 never errors on it, the spec calls out-of-sequence
  recoverable, and an INVALID_SEQUENCE for it would end a MAVSDK upload that was going well.
  Our own retry timer asks again for the expected item if the request really was lost.
- Peers are told apart by their MAVLink (sysid, compid), as PX4 and ArduPilot do; replies go to
  the link target the peer's latest message came from (a router may duplicate a GCS's packets
  over two paths, which must not make it a second GCS).
- A repeated MISSION_COUNT from the uploading peer restarts the upload (ArduPilot; PX4 issue
  #3051 shows what refusing it costs). Other peers meanwhile: "Two ground stations" below.
- The last item repeated after the commit is ACKed ACCEPTED again (PX4): the client lost our ACK.
  Any other item with no upload in progress: MAV_MISSION_ERROR (PX4).
- MISSION_COUNT 0 clears the plan and ACKs ACCEPTED (spec). CLEAR_ALL during an upload of that
  type, from anyone: MAV_MISSION_ERROR (ArduPilot; PX4 says "IGN CLEAR CMD: Busy" and sends no ACK,
  which leaves the GCS to time out), the plan kept.
- Three plan types, each uploaded, stored, persisted, downloaded and cleared on its own (the
  devguide: "must be stored and handled separately"): the flight plan, the geofence and the rally
  points (MAV_PROTOCOL_CAPABILITY_MISSION_FENCE / _RALLY in AUTOPILOT_VERSION). A fence or rally
  item is judged by its plan type's rules as it arrives and the fence as a whole when the last item
  has (slidequad_fc/plan_checks.py: the codes and capacities of the profile's autopilot,
  `plan_rules`); a refusal at either point ends the upload and leaves the stored plan as it was.
  Item 0 is home (ArduPilot) in the flight plan only; only the flight plan has a current item.
  An unknown mission type (e.g. 3) is MAV_MISSION_UNSUPPORTED for every request.
- Download: MISSION_REQUEST_LIST opens a per-peer session holding a snapshot, so two GCSs can
  download at once and an upload committed meanwhile cannot mix two plans in one download;
  requests come in any order, any number of times (MAVProxy pipelines). A request with no session
  is answered from the current plan; one beyond the plan gets MAV_MISSION_ERROR (PX4).
- Legacy MISSION_REQUEST is answered with MISSION_ITEM (float). The devguide says to answer as
  though it were MISSION_REQUEST_INT, but PX4 and ArduPilot both answer MISSION_ITEM and pymavlink
  scripts wait for exactly that. Legacy MISSION_ITEM in an upload is accepted as it comes. We
  request with MISSION_REQUEST_INT (MAVSDK refuses MISSION_REQUEST from a non-ArduPilot vehicle);
  a MISSION_ACK(UNSUPPORTED) from the uploader switches the request type and asks again (PX4).
- MISSION_SET_CURRENT: on success MISSION_CURRENT is broadcast, on failure a STATUSTEXT (spec
  "Set Current Mission Item"); the current item does not change.
- opaque_id (the plan id, `Mission.opaque_id`, 0 without a plan) goes into the final MISSION_ACK
  of an upload, MISSION_COUNT and MISSION_CURRENT.mission_id (spec "Detecting Mission/Plan
  Changes"), as the MAVLink 2 extension fields of extensions.py; MISSION_CURRENT carries the
  fence's and the rally points' ids too (fence_id, rally_points_id). Error and other ACKs carry 0.

Two ground stations. An upload has one partner, the (sysid, compid) whose MISSION_COUNT opened it,
until it commits, fails, is cancelled or times out; the other peers are refused the way the
profile's autopilot refuses them (`busy_result`, `download_during_upload`: profiles.py), since
that is what their ground stations are written against. Both autopilots hold one upload at a time
per mission type for the whole vehicle (PX4's `_transfer_in_progress` spans its MAVLink instances,
ArduPilot's MissionItemProtocol objects are shared by all links).
- MISSION_COUNT from another peer: PX4 MAV_MISSION_ERROR ("Request from another partner while
  receiving", and across instances "Transfer over different mavlink instance"), ArduPilot
  MAV_MISSION_DENIED; the generic profile DENIED (the enum: "not accepting any mission commands
  from this communication partner"). QGC ends its transaction on either ("Vehicle returned error"),
  MAVSDK reports ProtocolError / Denied; gcs_scripts raises GcsError. A STATUSTEXT says why.
- A mission item from another peer: the same code. (PX4 only says "REJ. MIS ITEM: partner id
  mismatch" in a STATUSTEXT; ArduPilot checks the sequence number first and may say
  INVALID_SEQUENCE; one answer that names the real reason serves both.)
- A download of the type being uploaded (MISSION_REQUEST_LIST, MISSION_REQUEST(_INT)): PX4 serves
  it from the stored plan, which its upload does not touch (it writes the other dataman buffer); a
  GCS on another MAVLink instance gets the old plan, as here (on the uploading instance itself PX4
  ignores the list, its one state machine being busy). ArduPilot overwrites its plan item by item
  as it receives, so it denies downloads until the upload ends: MAV_MISSION_DENIED, as here under
  the ardupilot profile. Our upload is staged, so serving a download cannot mix two plans either way.
- Progress of the partner's upload, and only that, resets its timeout: a second GCS retrying its
  refused MISSION_COUNT does not keep a dead upload alive (it does on PX4, whose timer counts any
  message received). A partner that disappears is given up after TRANSFER_TIMEOUT_US with
  OPERATION_CANCELLED to its address and a STATUSTEXT, the old plan untouched, and the next
  MISSION_COUNT from anyone opens a new upload. (PX4 gives up after 5 s with "Operation timeout"
  and no ACK, ArduPilot after 8 s with OPERATION_CANCELLED and "Mission upload timeout"; our 5 s
  is PX4's for both profiles: a GCS never depends on the vehicle's timeout, only on being free again.)
- One upload at a time for the whole vehicle, whatever its type: a fence upload while the mission
  uploads (QGC sends them one after the other, each after the other's ACK) is refused as another
  partner's would be (PX4's one `_transfer_in_progress`), and the mission upload goes on.
- Peers with the same (sysid, compid), two QGCs left at 255/190, are one partner to the vehicle
  (as to both autopilots): a MISSION_COUNT of the second restarts the first's upload. Give each
  GCS its own system id.

Partial writes (MISSION_WRITE_PARTIAL_LIST, `partial_writes`): PX4's mission manager has no case for
the message, so under the px4 profile it is ignored (no answer, nothing changed). ArduPilot serves
it for every plan type through the same protocol object as a full upload, and so do we (ardupilot
and generic profiles):
- The range is start_index..end_index, both inclusive, against the stored count n: start <= end <=
  n, else MAV_MISSION_ERROR and a STATUSTEXT ("Flight plan update rejected"), nothing changed (a
  negative index, the fields being int16, is out of range). end = n appends one item (the devguide's
  message text: a start above the list size is rejected).
- Any upload in progress, even the asking GCS's own: MAV_MISSION_DENIED (ArduPilot: it "may lead
  to storing a whole bunch of empty items"). An unknown type: MAV_MISSION_UNSUPPORTED.
- Then it is an upload like a whole plan's: items requested one by one from start (MISSION_REQUEST_INT,
  or MISSION_REQUEST after an UNSUPPORTED), each judged as it arrives, the same retry, timeout,
  out-of-sequence and two-GCS rules, downloads of that type refused meanwhile (ardupilot), and the
  final MISSION_ACK(ACCEPTED) carries the plan's new id. Only the items start..end change; the rest
  of the plan, its count (but for an append) and the current item stay: the item being flown goes
  on as it began (slidequad_fc/mission_executor.py, "items edited in place").
- Where ArduPilot stores as it receives, so do we, unlike a whole upload: flight plan items and
  rally points are written one by one as they are accepted, so a partial write cut short (timeout,
  a refused item, a cancel) leaves those received before in place. The fence is staged (ArduPilot's
  fence protocol keeps a copy of the stored items and writes the fence whole at the end): judged as
  a whole when the last item has come, stored then or not at all, and it cannot grow (an item at
  seq n: MAV_MISSION_INVALID_SEQUENCE, the upload ends). An item past the plan type's capacity:
  MAV_MISSION_ERROR.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Hashable

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.extensions import MissionAck, MissionCount, MissionCurrent
from firmware_sim.mavlink.param_support import unsupported_item_param
from firmware_sim.mavlink.service import BROADCAST, Partner, ProtocolServer, Send, statustext_messages
from slidequad_fc.mission_executor import MissionState
from slidequad_fc.mission_items import (ACCEPTED, SUPPORTED_FRAMES, Check, Mission, MissionItem, MissionStore,
                                        check_count, coordinate_to_float, coordinates_from_float, edited_items,
                                        legacy_frame)
from slidequad_fc.plan_checks import PX4_RULES, PlanRules, check_plan, check_plan_item

RETRY_INTERVAL_US = 250_000
TRANSFER_TIMEOUT_US = 5_000_000
NO_MISSION_TOTAL = 0xFFFF  # MISSION_CURRENT.total when there is no plan (common.xml)
_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
_FENCE = mavlink.MAV_MISSION_TYPE_FENCE

MissionStatus = Callable[[], tuple[MissionState, bool]]  # the commander's: progress, whether in MISSION mode
MAV_MISSION_STATE = {MissionState.NO_MISSION: mavlink.MISSION_STATE_NO_MISSION,
                     MissionState.NOT_STARTED: mavlink.MISSION_STATE_NOT_STARTED,
                     MissionState.ACTIVE: mavlink.MISSION_STATE_ACTIVE,
                     MissionState.PAUSED: mavlink.MISSION_STATE_PAUSED,
                     MissionState.COMPLETE: mavlink.MISSION_STATE_COMPLETE}
MISSION_MODE_IN_MISSION, MISSION_MODE_SUSPENDED = 1, 2  # MISSION_CURRENT.mission_mode (0: unknown)


@dataclass
class _Upload:
    """A whole plan (MISSION_COUNT: items 0..count-1) or a partial write (items first_seq..last_seq)."""

    partner: Partner
    target: Hashable
    mission_type: int
    count: int  # the plan's item count once the upload is done
    last_progress_us: int
    last_request_us: int
    first_seq: int
    last_seq: int
    partial: bool = False
    items: list[MissionItem] = field(default_factory=list)
    legacy_requests: bool = False

    @property
    def expected_seq(self) -> int:
        return self.first_seq + len(self.items)


@dataclass
class _Download:
    mission: Mission
    current_seq: int
    last_activity_us: int


@dataclass(frozen=True)
class _Commit:
    """The last completed upload, so a repeat of its final item can be ACKed again."""

    partner: Partner
    mission_type: int
    last_seq: int
    generation: int


class MissionServer(ProtocolServer):
    """Mission upload/download/clear/set-current for one vehicle component (see the module notes)."""

    # mission messages may also name the mission planner component (PX4 accepts it the same way)
    EXTRA_COMPONENTS = (mavlink.MAV_COMP_ID_MISSIONPLANNER,)

    def __init__(self, store: MissionStore, system_id: int, component_id: int, send: Send, *,
                 item0_is_home: bool = False, mission_status: MissionStatus | None = None,
                 busy_result: int = mavlink.MAV_MISSION_DENIED, download_during_upload: bool = True,
                 retry_interval_us: int = RETRY_INTERVAL_US, transfer_timeout_us: int = TRANSFER_TIMEOUT_US,
                 rejects_reserved_params: bool = False, plan_rules: PlanRules = PX4_RULES,
                 partial_writes: bool = True):
        """`item0_is_home`: ArduPilot convention, item 0 of the flight plan is home (stored and
        returned as uploaded, never current, not counted in MISSION_CURRENT.total, no jump target).
        `mission_status`: the commander's (MissionState, in MISSION mode) for MISSION_CURRENT.
        `busy_result`, `download_during_upload`: how other peers are answered during an upload
        (module notes, "Two ground stations"). `rejects_reserved_params`: an item setting a param the
        autopilot does not read is refused with MAV_MISSION_INVALID_PARAMn (PX4, param_support.py).
        `plan_rules`: how fence and rally plans are judged (the profile's autopilot, plan_checks.py).
        `partial_writes`: MISSION_WRITE_PARTIAL_LIST is served as ArduPilot serves it; False: ignored,
        no answer (PX4, which has no handler for it). Module notes, "Partial writes"."""
        self.store = store
        self.system_id = system_id
        self.component_id = component_id
        self._send = send
        self.item0_is_home = item0_is_home
        self._busy = Check(busy_result, "Mission upload in progress with another GCS")
        self.download_during_upload = download_during_upload
        self._mission_status = mission_status
        self.retry_interval_us = retry_interval_us
        self.transfer_timeout_us = transfer_timeout_us
        self.rejects_reserved_params = rejects_reserved_params
        self.plan_rules = plan_rules
        self.partial_writes = partial_writes
        self._upload: _Upload | None = None
        self._downloads: dict[tuple[Partner, int], _Download] = {}
        self._last_commit: _Commit | None = None
        # items accepted in uploads and sent in downloads: the link keeps answering a transfer
        # within one tick while this moves (traffic that moves nothing gets no more of its time)
        self.items_moved = 0

    @property
    def first_item_seq(self) -> int:
        """The first item that can be flown or made current (1 when item 0 is home)."""
        return 1 if self.item0_is_home else 0

    @property
    def upload_in_progress(self) -> bool:
        return self._upload is not None

    @property
    def transfer_in_progress(self) -> bool:
        """An upload or a download is under way (the link then answers faster)."""
        return self._upload is not None or bool(self._downloads)

    def opaque_id(self, mission_type: int = _MISSION) -> int:
        """The stored plan's id (0: none), for MISSION_CURRENT.mission_id and friends."""
        return self.store.mission(mission_type).opaque_id

    # --- entry points --------------------------------------------------------------------------

    def update(self, now_us: int) -> None:
        """Re-request a lost upload item, give up a stalled upload, forget idle download sessions."""
        upload = self._upload
        if upload is not None:
            if now_us - upload.last_progress_us >= self.transfer_timeout_us:
                self._upload = None
                self._reject(upload.partner, upload.target, upload.mission_type,
                             Check(mavlink.MAV_MISSION_OPERATION_CANCELLED, "Mission upload timed out"))
            elif now_us - upload.last_request_us >= self.retry_interval_us:
                self._request_item(upload, now_us)
        for key, session in list(self._downloads.items()):
            if now_us - session.last_activity_us >= self.transfer_timeout_us:
                del self._downloads[key]

    def set_current(self, seq: int) -> bool:
        """Make `seq` the current item and broadcast MISSION_CURRENT; False and no change if invalid.

        Also the action behind MAV_CMD_DO_SET_MISSION_CURRENT (the command server ACKs FAILED on
        False, as common.xml asks).
        """
        if seq < self.first_item_seq or not self.store.set_current(seq):
            return False
        self._send(self.current_message(), BROADCAST)
        return True

    def current_message(self) -> MissionCurrent:
        """MISSION_CURRENT for the stream (~1 Hz) and for set-current events."""
        mission = self.store.mission(_MISSION)
        flyable = max(0, len(mission.items) - self.first_item_seq)
        state, mode = mavlink.MISSION_STATE_UNKNOWN, 0
        if self._mission_status is not None:
            progress, in_mission = self._mission_status()
            state = MAV_MISSION_STATE[progress]
            mode = MISSION_MODE_IN_MISSION if in_mission else MISSION_MODE_SUSPENDED
        if not flyable:
            state = mavlink.MISSION_STATE_NO_MISSION
        return MissionCurrent(self.store.current_seq, flyable or NO_MISSION_TOTAL, state, mode, mission.opaque_id,
                              self.opaque_id(mavlink.MAV_MISSION_TYPE_FENCE),
                              self.opaque_id(mavlink.MAV_MISSION_TYPE_RALLY))

    # --- upload --------------------------------------------------------------------------------

    def _on_count(self, msg, partner: Partner, target, now_us: int) -> None:
        mission_type = msg.mission_type
        if not self.store.supports(mission_type):
            self._reject(partner, target, mission_type, _unsupported_type(mission_type))
            return
        if self._busy_with_other(partner, mission_type):
            self._reject(partner, target, mission_type, self._busy)
            return
        self._upload = None  # the same peer counting again restarts its upload
        self._last_commit = None
        verdict = check_count(msg.count, self.plan_rules.capacity(mission_type))
        if not verdict.accepted:
            self._reject(partner, target, mission_type, verdict)
        elif msg.count == 0:
            self.store.clear(mission_type)
            self._ack(partner, target, mission_type, mavlink.MAV_MISSION_ACCEPTED)
        else:
            self._upload = _Upload(partner, target, mission_type, msg.count, now_us, now_us, 0, msg.count - 1)
            self._request_item(self._upload, now_us)

    def _on_write_partial(self, msg, partner: Partner, target, now_us: int) -> None:
        """MISSION_WRITE_PARTIAL_LIST: request items start..end (inclusive) to replace those stored."""
        if not self.partial_writes:
            return
        mission_type = msg.mission_type
        if not self.store.supports(mission_type):
            self._reject(partner, target, mission_type, _unsupported_type(mission_type))
            return
        if self._upload is not None:  # ArduPilot: denied while it receives, even from the uploading GCS
            self._reject(partner, target, mission_type, Check(mavlink.MAV_MISSION_DENIED, "Mission upload in progress"))
            return
        stored = len(self.store.mission(mission_type).items)
        start, end = msg.start_index, msg.end_index  # int16 on the wire: a negative index is out of range too
        if not 0 <= start <= end <= stored:
            self._reject(partner, target, mission_type,
                         Check(mavlink.MAV_MISSION_ERROR, f"Flight plan update rejected: {start}..{end} of {stored}"))
            return
        self._last_commit = None
        self._upload = _Upload(partner, target, mission_type, max(stored, end + 1), now_us, now_us, start, end,
                               partial=True)
        self._request_item(self._upload, now_us)

    def _on_item(self, msg, partner: Partner, target, now_us: int) -> None:
        mission_type = msg.mission_type
        if not self.store.supports(mission_type):
            self._reject(partner, target, mission_type, _unsupported_type(mission_type))
            return
        if self._repeats_last_commit(partner, mission_type, msg.seq):
            self._ack(partner, target, mission_type, mavlink.MAV_MISSION_ACCEPTED, self.opaque_id(mission_type))
            return
        upload = self._upload
        if upload is None or upload.mission_type != mission_type:
            self._reject(partner, target, mission_type, Check(mavlink.MAV_MISSION_ERROR, "No mission upload"))
            return
        if upload.partner != partner:
            self._reject(partner, target, mission_type, self._busy)
            return
        upload.target = target
        expected = upload.expected_seq
        if msg.seq != expected:
            if not (upload.items and msg.seq == expected - 1):  # not a duplicate of the item just accepted
                self._ack(partner, target, mission_type, mavlink.MAV_MISSION_INVALID_SEQUENCE)
                self._request_item(upload, now_us)
            return
        item = _item_from_message(msg)
        verdict = item if isinstance(item, Check) else self._check(msg, item, upload.count)
        if verdict.accepted and upload.partial:
            verdict = self._edit_verdict(item)
        if not verdict.accepted:
            self._upload = None
            self._reject(partner, target, mission_type, verdict)
            return
        upload.items.append(item)
        if upload.partial and mission_type != _FENCE:  # written as it arrives (module notes, "Partial writes")
            self.store.edit(mission_type, (item,))
        upload.last_progress_us = now_us
        self.items_moved += 1
        if upload.expected_seq <= upload.last_seq:
            self._request_item(upload, now_us)
        else:
            self._commit(upload)

    def _check(self, msg, item: MissionItem, count: int) -> Check:
        """The item's verdict: its frame first, then (PX4) the params it may set, then its values."""
        if self.rejects_reserved_params and item.mission_type == _MISSION and item.frame in SUPPORTED_FRAMES:
            param = unsupported_item_param(msg)
            if param is not None:
                return Check(mavlink.MAV_MISSION_INVALID_PARAM1 + param - 1,
                             f"Item {item.seq}: param{param} is not used by command {item.command}, leave it unset")
        first = self.first_item_seq if item.mission_type == _MISSION else 0
        return check_plan_item(item, count, first, self.plan_rules)

    def _edit_verdict(self, item: MissionItem) -> Check:
        """Whether a partial write can put `item` where its number says (ArduPilot's limits)."""
        if item.mission_type == _FENCE and item.seq >= len(self.store.mission(_FENCE).items):
            return Check(mavlink.MAV_MISSION_INVALID_SEQUENCE, f"Fence item {item.seq}: a partial write "
                                                               "cannot add to the fence")
        if item.seq >= self.plan_rules.capacity(item.mission_type):
            return Check(mavlink.MAV_MISSION_ERROR, f"Item {item.seq}: no room for it")
        return ACCEPTED

    def _commit(self, upload: _Upload) -> None:
        self._upload = None
        mission = self._store_upload(upload)
        if mission is not None:
            self._last_commit = _Commit(upload.partner, upload.mission_type, upload.last_seq, self.store.generation)
            self._ack(upload.partner, upload.target, upload.mission_type, mavlink.MAV_MISSION_ACCEPTED,
                      mission.opaque_id)

    def _store_upload(self, upload: _Upload) -> Mission | None:
        """Store what a completed upload brought; None (the refusal sent) if the plan as a whole is refused."""
        mission_type = upload.mission_type
        if upload.partial and mission_type != _FENCE:  # stored item by item as they came
            return self.store.mission(mission_type)
        whole = (edited_items(self.store.mission(mission_type).items, upload.items) if upload.partial
                 else tuple(upload.items))
        verdict = check_plan(mission_type, whole, self.plan_rules)
        if not verdict.accepted:
            self._reject(upload.partner, upload.target, mission_type, verdict)
            return None
        if upload.partial:  # the fence, staged: stored whole now (ArduPilot)
            return self.store.edit(mission_type, upload.items)
        return self.store.replace(mission_type, whole, self._initial_current(whole) if mission_type == _MISSION else 0)

    def _initial_current(self, items: tuple[MissionItem, ...]) -> int:
        """The first item flagged current (MAVSDK and QGC flag one), else the first flyable one."""
        first = self.first_item_seq if len(items) > self.first_item_seq else 0
        return next((item.seq for item in items[first:] if item.current == 1), first)

    def _request_item(self, upload: _Upload, now_us: int) -> None:
        seq = upload.expected_seq
        request = mavlink.MAVLink_mission_request_message if upload.legacy_requests \
            else mavlink.MAVLink_mission_request_int_message
        self._send(request(upload.partner.system_id, upload.partner.component_id, seq, upload.mission_type),
                   upload.target)
        upload.last_request_us = now_us

    def _repeats_last_commit(self, partner: Partner, mission_type: int, seq: int) -> bool:
        commit = self._last_commit
        return (commit is not None and commit.partner == partner and commit.mission_type == mission_type
                and commit.last_seq == seq and commit.generation == self.store.generation)

    def _busy_with_other(self, partner: Partner, mission_type: int) -> bool:
        upload = self._upload
        return upload is not None and (upload.partner != partner or upload.mission_type != mission_type)

    # --- download ------------------------------------------------------------------------------

    def _download_refused(self, mission_type: int) -> bool:
        """Downloads wait for an upload of their type under the ardupilot profile (module notes)."""
        upload = self._upload
        return not self.download_during_upload and upload is not None and upload.mission_type == mission_type

    def _on_request_list(self, msg, partner: Partner, target, now_us: int) -> None:
        mission_type = msg.mission_type
        if not self.store.supports(mission_type):
            self._reject(partner, target, mission_type, _unsupported_type(mission_type))
            return
        if self._download_refused(mission_type):
            self._reject(partner, target, mission_type, _DOWNLOAD_DENIED)
            return
        mission = self.store.mission(mission_type)
        self._downloads[(partner, mission_type)] = _Download(mission, self.store.current_seq, now_us)
        self._send(MissionCount(partner.system_id, partner.component_id, len(mission.items), mission_type,
                                mission.opaque_id), target)

    def _on_request(self, msg, partner: Partner, target, now_us: int) -> None:
        mission_type = msg.mission_type
        if not self.store.supports(mission_type):
            self._reject(partner, target, mission_type, _unsupported_type(mission_type))
            return
        if self._download_refused(mission_type):
            self._reject(partner, target, mission_type, _DOWNLOAD_DENIED)
            return
        session = self._downloads.get((partner, mission_type))
        if session is not None:
            session.last_activity_us = now_us
            mission, current_seq = session.mission, session.current_seq
        else:
            mission, current_seq = self.store.mission(mission_type), self.store.current_seq
        if msg.seq >= len(mission.items):
            self._reject(partner, target, mission_type,
                         Check(mavlink.MAV_MISSION_ERROR, f"No mission item {msg.seq}"))
            return
        item = mission.items[msg.seq]
        current = int(mission_type == _MISSION and item.seq == current_seq)
        build = _legacy_item_message if msg.get_type() == "MISSION_REQUEST" else _item_int_message
        self._send(build(item, partner, current), target)
        self.items_moved += 1

    # --- acks, clear, set current ----------------------------------------------------------------

    def _on_ack(self, msg, partner: Partner, target, now_us: int) -> None:
        upload = self._upload
        if upload is not None and upload.partner == partner and upload.mission_type == msg.mission_type:
            if msg.type == mavlink.MAV_MISSION_UNSUPPORTED:  # the peer wants the other request type
                upload.legacy_requests = not upload.legacy_requests
                self._request_item(upload, now_us)
            elif msg.type != mavlink.MAV_MISSION_ACCEPTED:  # the peer cancelled or failed: idle, plan kept
                self._upload = None
            return
        self._downloads.pop((partner, msg.mission_type), None)

    def _on_clear_all(self, msg, partner: Partner, target, now_us: int) -> None:
        mission_type = msg.mission_type
        if mission_type == mavlink.MAV_MISSION_TYPE_ALL:
            types = self.store.supported_types
        elif self.store.supports(mission_type):
            types = (mission_type,)
        else:
            self._reject(partner, target, mission_type, _unsupported_type(mission_type))
            return
        if self._upload is not None and self._upload.mission_type in types:
            self._reject(partner, target, mission_type, Check(mavlink.MAV_MISSION_ERROR, "Mission upload in progress"))
            return
        for each in types:
            self.store.clear(each)
        self._ack(partner, target, mission_type, mavlink.MAV_MISSION_ACCEPTED)

    def _on_set_current(self, msg, partner: Partner, target, now_us: int) -> None:
        if not self.set_current(msg.seq):
            self._warn(f"No mission item {msg.seq} to make current", BROADCAST)

    # --- sending -------------------------------------------------------------------------------

    def _ack(self, partner: Partner, target, mission_type: int, result: int, opaque_id: int = 0) -> None:
        self._send(MissionAck(partner.system_id, partner.component_id, result, mission_type, opaque_id), target)

    def _reject(self, partner: Partner, target, mission_type: int, verdict: Check) -> None:
        """End an operation with an error ACK, and say why in a STATUSTEXT for the user's screen."""
        self._ack(partner, target, mission_type, verdict.result)
        self._warn(verdict.reason, target)

    def _warn(self, text: str, target) -> None:
        for message in statustext_messages(mavlink.MAV_SEVERITY_WARNING, text):
            self._send(message, target)

    _HANDLERS = {"MISSION_COUNT": _on_count, "MISSION_WRITE_PARTIAL_LIST": _on_write_partial,
                 "MISSION_ITEM_INT": _on_item, "MISSION_ITEM": _on_item,
                 "MISSION_REQUEST_LIST": _on_request_list, "MISSION_REQUEST_INT": _on_request,
                 "MISSION_REQUEST": _on_request, "MISSION_ACK": _on_ack, "MISSION_CLEAR_ALL": _on_clear_all,
                 "MISSION_SET_CURRENT": _on_set_current}
    MESSAGE_TYPES = frozenset(_HANDLERS)  # what the link should route here


_DOWNLOAD_DENIED = Check(mavlink.MAV_MISSION_DENIED, "Mission upload in progress")  # ArduPilot's code for it


def _unsupported_type(mission_type: int) -> Check:
    return Check(mavlink.MAV_MISSION_UNSUPPORTED, f"Mission type {mission_type} not supported")


def _item_from_message(msg) -> MissionItem | Check:
    """The item a MISSION_ITEM_INT carries as is, or a legacy MISSION_ITEM's after scaling x, y."""
    if msg.get_type() == "MISSION_ITEM":
        coordinates = coordinates_from_float(msg.frame, msg.command, msg.x, msg.y)
        if isinstance(coordinates, Check):
            return coordinates
        x, y = coordinates
    else:
        x, y = msg.x, msg.y
    return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                       msg.param3, msg.param4, x, y, msg.z, msg.mission_type)


def _item_int_message(item: MissionItem, partner: Partner, current: int) -> mavlink.MAVLink_mission_item_int_message:
    return mavlink.MAVLink_mission_item_int_message(
        partner.system_id, partner.component_id, item.seq, item.frame, item.command, current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, item.mission_type)


def _legacy_item_message(item: MissionItem, partner: Partner, current: int) -> mavlink.MAVLink_mission_item_message:
    return mavlink.MAVLink_mission_item_message(
        partner.system_id, partner.component_id, item.seq, legacy_frame(item.frame), item.command, current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        coordinate_to_float(item.frame, item.command, item.x),
        coordinate_to_float(item.frame, item.command, item.y), item.z, item.mission_type)
