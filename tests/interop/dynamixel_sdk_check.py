"""ROBOTIS's own Python SDK (PyPI dynamixel-sdk) against `taut hw emulate
dynamixel`: what the vendor's reading of Protocol 2.0 gets from the emulator.
Prints one JSON object; tests/tests/hardware.rs asserts its numbers.

usage: dynamixel_sdk_check.py PORT
The emulator serves ids 1 and 2 (XM430-W350, position 0), 3 with hardware
error bits 4 (overheating), 4 answering with bad CRCs, and 5 silent.
"""

import json
import sys
import time

from dynamixel_sdk import (
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

ADDR_OPERATING_MODE = 11
ADDR_TORQUE_ENABLE = 64
ADDR_HARDWARE_ERROR = 70
ADDR_GOAL_POSITION = 116
ADDR_PRESENT_CURRENT = 126
ADDR_PRESENT_POSITION = 132
ADDR_PRESENT_VOLTAGE = 144


def signed32(v):
    return v - (1 << 32) if v >= 1 << 31 else v


def main():
    port = PortHandler(sys.argv[1])
    assert port.openPort(), "open"
    assert port.setBaudRate(1000000), "baud"
    ph = PacketHandler(2.0)
    out = {}

    model, res, err = ph.ping(port, 1)
    out["ping"] = {"model": model, "result": res, "error": err}

    mode, res, err = ph.read1ByteTxRx(port, 1, ADDR_OPERATING_MODE)
    out["mode_before"] = mode
    res, err = ph.write1ByteTxRx(port, 1, ADDR_OPERATING_MODE, 4)
    out["write_mode"] = {"result": res, "error": err}
    out["mode_after"] = ph.read1ByteTxRx(port, 1, ADDR_OPERATING_MODE)[0]
    volts, res, err = ph.read2ByteTxRx(port, 1, ADDR_PRESENT_VOLTAGE)
    out["voltage"] = volts

    # Torque on, then the EEPROM is locked: an access error (7).
    for dxl in (1, 2):
        ph.write1ByteTxRx(port, dxl, ADDR_TORQUE_ENABLE, 1)
    res, err = ph.write1ByteTxRx(port, 1, ADDR_OPERATING_MODE, 3)
    out["eeprom_with_torque"] = {"result": res, "error": err}

    # One goal by a plain write (a negative, multi-turn one).
    res, err = ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, (-3000) & 0xFFFFFFFF)
    out["write_goal"] = {"result": res, "error": err}
    goal, res, err = ph.read4ByteTxRx(port, 1, ADDR_GOAL_POSITION)
    out["goal_read"] = signed32(goal)

    # Sync write of both goals, then sync read of current..position.
    sw = GroupSyncWrite(port, ph, ADDR_GOAL_POSITION, 4)
    for dxl, g in ((1, 1500), (2, -2500)):
        sw.addParam(dxl, list((g & 0xFFFFFFFF).to_bytes(4, "little")))
    out["sync_write"] = sw.txPacket()
    time.sleep(1.0)
    sr = GroupSyncRead(port, ph, ADDR_PRESENT_CURRENT, 10)
    for dxl in (1, 2):
        sr.addParam(dxl)
    out["sync_read"] = sr.txRxPacket()
    out["sync_positions"] = [
        signed32(sr.getData(dxl, ADDR_PRESENT_POSITION, 4))
        if sr.isAvailable(dxl, ADDR_PRESENT_POSITION, 4)
        else None
        for dxl in (1, 2)
    ]

    # Faults: a hardware error (alert bit in every status), bad CRC, silence.
    _, res, err = ph.ping(port, 3)
    out["hw_ping"] = {"result": res, "error": err}
    bits, res, err = ph.read1ByteTxRx(port, 3, ADDR_HARDWARE_ERROR)
    out["hw_bits"] = bits
    _, res, err = ph.ping(port, 4)
    out["bad_crc"] = {"result": res, "text": ph.getTxRxResult(res)}
    _, res, err = ph.ping(port, 5)
    out["silent"] = {"result": res, "text": ph.getTxRxResult(res)}

    # A sync read with a silent servo in the list fails for the group.
    sr = GroupSyncRead(port, ph, ADDR_PRESENT_POSITION, 4)
    for dxl in (1, 5):
        sr.addParam(dxl)
    out["sync_read_with_silent"] = sr.txRxPacket()

    # Broadcast ping: every servo that answers cleanly, in id order.
    ids, res = ph.broadcastPing(port)
    out["broadcast"] = {"result": res, "ids": sorted(ids)}

    # An address past the table: a data range error (4).
    _, res, err = ph.readTxRx(port, 1, 254, 4)
    out["out_of_table"] = {"result": res, "error": err}

    # Reboot: torque off again.
    res, err = ph.reboot(port, 1)
    out["reboot"] = {"result": res, "error": err}
    time.sleep(0.1)
    out["torque_after_reboot"] = ph.read1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE)[0]

    out["comm_success"] = COMM_SUCCESS
    port.closePort()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
