#!/usr/bin/env python3
"""Writes reference/fixture.csv: pymavlink's DFReader reading fixture.bin, for the DataFlash
reader's tests.

Run once with pymavlink from PyPI (`pip install pymavlink`); the tests need no Python. One line
per message but FMT, in file order: the message type's name, then its fields in the order of
its FMT, numbers as Python's repr of the double that pymavlink gives (centidegree fields
already scaled by 0.01, as pymavlink scales them), text as pymavlink decodes it.
"""
import importlib.metadata
import os

from pymavlink import DFReader

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    print("pymavlink", importlib.metadata.version("pymavlink"))
    log = DFReader.DFReader_binary(os.path.join(HERE, "fixture.bin"), zero_time_base=True)
    os.makedirs(os.path.join(HERE, "reference"), exist_ok=True)
    with open(os.path.join(HERE, "reference", "fixture.csv"), "w") as out:
        out.write("type,fields...\n")
        while True:
            m = log.recv_msg()
            if m is None:
                break
            name = m.get_type()
            if name == "FMT":
                continue
            cells = [name]
            for f in m.get_fieldnames():
                v = getattr(m, f)
                if isinstance(v, bytes):
                    v = v.rstrip(b"\0").decode()
                cells.append(str(v) if isinstance(v, str) else repr(float(v)))
            out.write(",".join(cells) + "\n")


if __name__ == "__main__":
    main()
