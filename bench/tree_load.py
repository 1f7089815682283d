#!/usr/bin/env python3
"""Tree file loading: linear in the file, and files beyond the limits refused fast (issue 16 §4, issue 18).

Prints seconds to parse a tree whose one element holds N lines of text (40,000 lines was 4.9 s and
200,000 lines 203 s while the text grew chunk by chunk), seconds to refuse a 50 MB tree file, and
seconds to validate then refuse a 2 KB file whose SubTrees expand to a million nodes.

    python bench/tree_load.py --json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from cell.clock import SimClock
from cell.errors import SourceError, SourceErrors
from cell.tree.document import load_document
from cell.tree.loader import load_tree
from cell.tree.node import TreeContext
from cell.tree.registry import NodeRegistry
from cell.tree.xmlfile import parse_xml


def text_tree(lines: int) -> bytes:
    body = "".join(f"{i:010d}\n" for i in range(lines))   # 11 bytes a line, as in the issue
    return (f'<root BTCPP_format="4"><BehaviorTree ID="M"><AlwaysSuccess>{body}</AlwaysSuccess>'
            "</BehaviorTree></root>").encode()


def seconds(work) -> float:
    start = time.perf_counter()
    work()
    return time.perf_counter() - start


def refused(work) -> None:
    try:
        work()
    except (SourceError, SourceErrors):
        return
    raise SystemExit("expected a refusal")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    result: dict[str, float] = {}
    for lines in (40_000, 200_000):
        data = text_tree(lines)
        result[f"parse_{lines}_text_lines_s"] = seconds(lambda data=data: parse_xml(data, "t.xml"))
    registry = NodeRegistry.with_builtins()
    with tempfile.TemporaryDirectory() as folder:
        big = Path(folder) / "big.xml"
        with big.open("w", encoding="utf-8") as out:
            out.write('<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence>')
            chunk = '<AlwaysSuccess name="n"/>\n' * 10_000
            while out.tell() < 50_000_000:
                out.write(chunk)
            out.write("</Sequence></BehaviorTree></root>")
        result["refuse_50_MB_file_s"] = seconds(lambda: refused(lambda: load_document(big)))
        many = Path(folder) / "many.xml"
        trees = "".join(f'<BehaviorTree ID="L{i}"><Sequence>' + f'<SubTree ID="L{i + 1}"/>' * 10
                        + "</Sequence></BehaviorTree>" for i in range(6))
        many.write_text(f'<root BTCPP_format="4" main_tree_to_execute="L0">{trees}'
                        '<BehaviorTree ID="L6"><AlwaysSuccess/></BehaviorTree></root>', encoding="utf-8")
        result["refuse_million_node_subtrees_s"] = seconds(lambda: refused(lambda: load_tree(
            many, registry, TreeContext(clock=SimClock()))))
    if args.json:
        print(json.dumps({k: round(v, 4) for k, v in result.items()}))
    else:
        for key, value in result.items():
            print(f"{key:36s} {value:8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
