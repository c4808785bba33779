"""docs/protocol.md, protocol.h and host/link/protocol.py name the same codes and types."""

from __future__ import annotations

import re
from pathlib import Path

from host.link import protocol as P

ROOT = Path(__file__).resolve().parents[2]


def _doc_table(section: str) -> str:
    text = (ROOT / "docs/protocol.md").read_text()
    start = text.index(section)
    return text[start:text.index("\n## ", start)]


def test_error_codes_match_doc_and_c_header():
    rows = re.findall(r"^\| (\d+) \| ([A-Z_]+) \|", _doc_table("## 4. Error codes"), re.M)
    assert {int(n): name for n, name in rows} == {int(c): c.name for c in P.ErrorCode}
    header = (ROOT / "firmware/lib/protocol/protocol.h").read_text()
    c_codes = {name: int(v) for name, v in re.findall(r"#define PROTO_ERR_([A-Z_]+) (\d+)u", header)}
    c_codes.pop("COUNT")
    assert c_codes == {c.name: int(c) for c in P.ErrorCode if c.name != "OK"}


def test_message_types_match_doc_and_c_header():
    rows = re.findall(r"^\| 0x([0-9A-F]{2}) \| ([A-Z_]+) \|", _doc_table("## 3. Messages"), re.M)
    assert {int(h, 16): name for h, name in rows} == {int(t): t.name for t in P.MsgType}
    header = (ROOT / "firmware/lib/protocol/protocol.h").read_text()
    c_types = {name: int(v, 16) for name, v in re.findall(r"#define MSG_([A-Z_]+) 0x([0-9A-F]{2})u", header)}
    assert c_types == {t.name: int(t) for t in P.MsgType}
