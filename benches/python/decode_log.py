"""Decodes a candump log the way a typical user would: python-can's log reader and
cantools with a DBC of the same messages. Prints frames/s. Used by
benches/replay_throughput.rs for the comparison."""

import sys
import time

import can
import cantools

db = cantools.database.load_file(sys.argv[1])
ids = {m.frame_id for m in db.messages}
start = time.perf_counter()
frames = 0
decoded = 0
for msg in can.CanutilsLogReader(sys.argv[2]):
    frames += 1
    if msg.arbitration_id in ids:
        db.decode_message(msg.arbitration_id, msg.data)
        decoded += 1
elapsed = time.perf_counter() - start
print(f"{frames} {decoded} {elapsed:.6f}")
