"""MAVLink FTP, which the vehicle does not implement: every request is NAKed at once.

An immediate NAK makes MAVProxy and QGC fall back to the parameter and mission protocols instead
of waiting out their FTP retries.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

FTP_OPCODE_NAK = 129
FTP_ERROR_UNKNOWN_COMMAND = 7
_PAYLOAD_BYTES = 251  # FILE_TRANSFER_PROTOCOL.payload


def ftp_nak(request) -> mavlink.MAVLink_file_transfer_protocol_message:
    """The NAK (UnknownCommand) of FILE_TRANSFER_PROTOCOL `request`, addressed to its sender."""
    payload = bytes(request.payload)
    seq = int.from_bytes(payload[0:2], "little")
    session, opcode = payload[2], payload[3]
    header = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([session, FTP_OPCODE_NAK, 1, opcode, 0, 0]) \
        + bytes(4)
    body = header + bytes([FTP_ERROR_UNKNOWN_COMMAND])
    return mavlink.MAVLink_file_transfer_protocol_message(0, request.get_srcSystem(), request.get_srcComponent(),
                                                          list(body.ljust(_PAYLOAD_BYTES, b"\0")))
