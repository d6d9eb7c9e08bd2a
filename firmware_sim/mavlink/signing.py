"""MAVLink 2 message signing: the vehicle's key, who may change it, and what an unsigned peer may do.

Signing authenticates, it does not encrypt (docs/signing.md). With a key set, every MAVLink 2 packet
the vehicle sends is signed (link id = the endpoint's index; MAVLink 1 packets cannot be), and what
arrives is checked by pymavlink's parser: the signature (SHA-256 of the key and the packet, 48 bits)
and the timestamp, which must grow on each stream (link id, system id, component id) and may be at
most a minute old on a stream not seen before. Every peer's parser shares one signing state, so a
packet captured on one address and re-sent from another is as old there as here.

What is not correctly signed (unsigned, signed with another key, or replayed) is judged by the
unsigned policy: `none` refuses all of it but RADIO_STATUS (what a telemetry radio inserts, as
ArduPilot accepts it) and a peer that has sent nothing else is not an audience (no telemetry on a
listening or TCP endpoint); `read` also lets through what only reads (heartbeats, parameter and
mission downloads, REQUEST_MESSAGE and the other read commands, FTP reads), never a write. Each
refusal is counted by reason; the first of each peer is said once on the console and in a
STATUSTEXT to that peer.

The key comes from the command line, the state file (where SETUP_SIGNING and the command line
store it, with the last timestamp, as ArduPilot keeps it), or SETUP_SIGNING: accepted while
disarmed, over any link while signing is off and only correctly signed while it is on, unless the
key is fixed (`SigningConfig.setup`). A key of zeros turns signing off (the spec).

Timestamps count 10 us since 2015-01-01 UTC. The vehicle's own never falls behind the wall clock
(its stand-in for GPS time, which ArduPilot uses), the newest timestamp received, or the stored one
plus a minute (ArduPilot's guard against replays across a restart).
"""

from __future__ import annotations

import hashlib
import sys
import time
from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.runtime.state_file import SigningKeyRecord

KEY_BYTES = 32
SIGNATURE_BYTES = 6
EPOCH_2015_UNIX_S = 1_420_070_400
TICKS_PER_S = 100_000  # a timestamp tick is 10 us
RESTART_GUARD_TICKS = 60 * TICKS_PER_S  # a stored timestamp is advanced by a minute at boot (ArduPilot)
UNSIGNED_POLICIES = ("none", "read")
_MAGIC_V2 = 0xFD
_IFLAG_SIGNED = 0x01

ALWAYS_ACCEPTED = frozenset({"RADIO_STATUS"})
READ_MESSAGES = frozenset({"HEARTBEAT", "TIMESYNC", "PING", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ",
                           "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"})
READ_COMMANDS = frozenset({mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                           mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, mavlink.MAV_CMD_GET_HOME_POSITION,
                           mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAV_CMD_RUN_PREARM_CHECKS})
# MAVLink FTP opcodes that change nothing: terminate, reset, list, open read-only, read, CRC, burst read
READ_FTP_OPCODES = frozenset({0, 1, 2, 3, 4, 5, 14, 15})
_FTP_OPCODE_BYTE = 3  # payload: seq (2 bytes), session, opcode, ...

REFUSAL_REASONS = ("unsigned", "bad_signature", "replay")


def key_from_passphrase(passphrase: str) -> bytes:
    """The key MAVProxy's `signing setup PASSPHRASE` derives: SHA-256 of the passphrase.
    ValueError for an empty one (most likely an unset shell variable, and it is stored)."""
    if not passphrase.strip():
        raise ValueError("a signing passphrase may not be empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def key_from_hex(text: str) -> bytes:
    """A key written as 64 hex digits; ValueError otherwise."""
    text = text.strip()
    if len(text) != 2 * KEY_BYTES:
        raise ValueError(f"a signing key is {2 * KEY_BYTES} hex digits, not {len(text)}")
    return bytes.fromhex(text)


def timestamp_of(unix_ns: int) -> int:
    """A signing timestamp (10 us ticks since 2015) for a Unix time in nanoseconds."""
    return max(0, unix_ns // 10_000 - EPOCH_2015_UNIX_S * TICKS_PER_S)


@dataclass(frozen=True)
class SigningConfig:
    """`key`: from the command line (None: whatever the state file holds; zeros: off), `unsigned`:
    the policy for what is not correctly signed, `setup`: whether SETUP_SIGNING may change the key."""

    key: bytes | None = None
    unsigned: str = "none"
    setup: bool = True

    def __post_init__(self):
        if self.unsigned not in UNSIGNED_POLICIES:
            raise ValueError(f"unsigned policy must be one of {', '.join(UNSIGNED_POLICIES)}, not {self.unsigned!r}")
        if self.key is not None and len(self.key) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes, not {len(self.key)}")


class _VerifyingParser(mavlink.MAVLink):
    """pymavlink's parser, with the signature checked before the timestamp: pymavlink notes a
    packet's timestamp for its stream before it compares signatures, so a packet signed with any
    key could push a stream ahead and lock its owner out. `clock_ticks` keeps the new-stream window
    on the wall clock."""

    def __init__(self, file, clock_ticks: Callable[[], int]):
        super().__init__(file)
        self._clock_ticks = clock_ticks

    def check_signature(self, msgbuf, srcSystem, srcComponent) -> bool:
        if not _signature_holds(self.signing.secret_key, msgbuf):
            return False
        self.signing.timestamp = max(self.signing.timestamp, self._clock_ticks())
        return super().check_signature(msgbuf, srcSystem, srcComponent)


def _signature_holds(key: bytes, msgbuf) -> bool:
    digest = hashlib.sha256(key)
    digest.update(msgbuf[:-SIGNATURE_BYTES])
    return digest.digest()[:SIGNATURE_BYTES] == msgbuf[-SIGNATURE_BYTES:]


class Signing:
    """The vehicle's signing state. The link takes its parsers from `parser`, has each endpoint's
    encoder sign with `outgoing(link_id)` and `stamp`, and asks `admit` about every decoded message;
    the vehicle routes SETUP_SIGNING to `handle` and sets `status_text` and `armed`. `save(key, timestamp)`
    stores the key (None: none) and the timestamp; `clock_ns` is the wall clock (Unix ns)."""

    MESSAGE_TYPES = ("SETUP_SIGNING",)

    def __init__(self, config: SigningConfig = SigningConfig(), stored: SigningKeyRecord | None = None,
                 save: Callable[[bytes | None, int], None] | None = None,
                 clock_ns: Callable[[], int] = time.time_ns):
        self.config = config
        self._save = save
        self._clock_ns = clock_ns
        self._rx = mavlink.MAVLinkSigning()  # shared by every peer's parser
        self._rx.allow_unsigned_callback = lambda mav, msg_id: True  # judged whole, in `admit`
        self._tx: list[mavlink.MAVLinkSigning] = []
        self.system_id = self.component_id = 0  # set by the vehicle
        self.status_text: Callable | None = None  # (severity, text, target) -> None
        self.armed: Callable[[], bool] = lambda: False
        self.counts = {"signed": 0, "unsigned_read": 0, "key_changes": 0, "setup_refused": 0,
                       **{f"refused_{reason}": 0 for reason in REFUSAL_REASONS}}
        self._told: set = set()  # peers told of a refusal
        key = config.key if config.key is not None else stored.secret_key if stored is not None else None
        self._rx.timestamp = stored.timestamp + RESTART_GUARD_TICKS if stored is not None else 0
        self._install(key)
        if config.key is not None and (stored is None or stored.secret_key != config.key):
            self._store()  # a key given at start-up is the vehicle's from now on, as one set by SETUP_SIGNING

    # ------------------------------------------------------------------ state
    @property
    def enabled(self) -> bool:
        return self._rx.secret_key is not None

    @property
    def mutes_new_peers(self) -> bool:
        """Whether a new peer gets telemetry only once something of its own is admitted (policy none)."""
        return self.enabled and self.config.unsigned == "none"

    def now_ticks(self) -> int:
        return timestamp_of(self._clock_ns())

    def timestamp(self) -> int:
        """The newest timestamp known: ours, received, or the clock's."""
        self._rx.timestamp = max(self._rx.timestamp, self.now_ticks())
        return self._rx.timestamp

    def _install(self, key: bytes | None) -> None:
        key = None if key is None or not any(key) else bytes(key)
        self._rx.secret_key = key
        for state in self._tx:
            state.secret_key, state.sign_outgoing = key, key is not None

    def _store(self) -> None:
        if self._save is not None:
            try:
                self._save(self._rx.secret_key, self.timestamp())
            except OSError as exc:  # a full disk must not take the vehicle down
                print(f"slidequad: could not save the signing key: {exc}", file=sys.stderr)

    def save_timestamp(self) -> None:
        """Store the timestamp reached (at exit), so the next boot starts after it."""
        if self.enabled:
            self._store()

    # ------------------------------------------------------------------ for the link
    def parser(self, file) -> mavlink.MAVLink:
        parser = _VerifyingParser(file, self.now_ticks)
        parser.signing = self._rx
        return parser

    def outgoing(self, link_id: int) -> mavlink.MAVLinkSigning:
        """The signing state of one endpoint's encoder (its link id); follows every key change."""
        state = mavlink.MAVLinkSigning()
        state.link_id = link_id
        state.secret_key, state.sign_outgoing = self._rx.secret_key, self.enabled
        self._tx.append(state)
        return state

    def stamp(self, state: mavlink.MAVLinkSigning) -> None:
        """Before a packet is signed: its timestamp not behind the clock nor anything received."""
        if state.sign_outgoing:
            state.timestamp = max(state.timestamp, self.timestamp())

    def admit(self, msg, peer) -> bool:
        """Whether a decoded message may reach the vehicle (counted; the first refusal of each peer told)."""
        if self._rx.secret_key is None:
            return True
        if msg.get_signed():
            self.counts["signed"] += 1
            return True
        kind = msg.get_type()
        if kind in ALWAYS_ACCEPTED or (self.config.unsigned == "read" and _reads_only(msg, kind)):
            self.counts["unsigned_read"] += 1
            return True
        reason = self._why_not_signed(msg)
        self.counts[f"refused_{reason}"] += 1
        self._tell(peer, msg, kind, reason)
        return False

    def _why_not_signed(self, msg) -> str:
        buf = msg.get_msgbuf()
        if buf[0] != _MAGIC_V2 or not buf[2] & _IFLAG_SIGNED:
            return "unsigned"
        return "replay" if _signature_holds(self._rx.secret_key, buf) else "bad_signature"

    def _tell(self, peer, msg, kind: str, reason: str) -> None:
        where = (peer.endpoint.name, peer.address)
        if where in self._told:
            return
        self._told.add(where)
        words = {"unsigned": "unsigned", "bad_signature": "wrongly signed", "replay": "replayed"}[reason]
        print(f"slidequad: refused {words} {kind} from {msg.get_srcSystem()}/{msg.get_srcComponent()} on "
              f"{peer.endpoint.name} {peer.address} (MAVLink signing is on; said once per peer)",
              file=sys.stderr, flush=True)
        if self.status_text is not None:
            self.status_text(mavlink.MAV_SEVERITY_WARNING, f"Signing: {words} {kind} refused", peer)

    # ------------------------------------------------------------------ SETUP_SIGNING
    def handle(self, msg, peer, now_us: int) -> None:
        if msg.target_system not in (0, self.system_id) or msg.target_component not in (0, self.component_id):
            return
        refusal = "key fixed" if not self.config.setup else "disarm first" if self.armed() else None
        if refusal is not None:
            self.counts["setup_refused"] += 1
            print(f"slidequad: SETUP_SIGNING refused: {refusal}", file=sys.stderr, flush=True)
            if self.status_text is not None:
                self.status_text(mavlink.MAV_SEVERITY_WARNING, f"Signing: SETUP_SIGNING refused, {refusal}", peer)
            return
        key = bytes(msg.secret_key)
        text = "Signing: off" if not any(key) else "Signing: new key" if self.enabled else "Signing: on"
        print(f"slidequad: {text} (SETUP_SIGNING from {msg.get_srcSystem()}/{msg.get_srcComponent()})",
              file=sys.stderr, flush=True)
        if self.status_text is not None:  # before the change: signed as the peers allowed so far can check
            self.status_text(mavlink.MAV_SEVERITY_NOTICE, text, None)
        self._rx.timestamp = max(self._rx.timestamp, msg.initial_timestamp)
        self._install(key)
        self.counts["key_changes"] += 1
        self._store()

    def summary(self) -> dict:
        """For the exit summary: whether signing is on, the policy, and every count."""
        return {"enabled": self.enabled, "unsigned": self.config.unsigned, **self.counts}


def _reads_only(msg, kind: str) -> bool:
    if kind in READ_MESSAGES:
        return True
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        return msg.command in READ_COMMANDS
    if kind == "FILE_TRANSFER_PROTOCOL":
        return msg.payload[_FTP_OPCODE_BYTE] in READ_FTP_OPCODES
    return False
