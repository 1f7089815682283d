#!/usr/bin/env python3
"""Tick overhead: trees loaded from BT.CPP XML by cell vs the same shape built from py-trees' own composites.

For 10, 100 and 1000 nodes (nested Sequences, fan-out 10, leaves that succeed, so every tick visits every
node), the median and p99 microseconds per tick of each, in one run. For scale, measured on a 2-core machine
like ours: py-trees 2.6 costs about 15.5 us per node per tick, BehaviorTree.CPP 4.10 about 0.31 us
(``tickExactlyOnce``). Target: ratio (ours / py-trees) <= 1.0.

    python bench/tick_overhead.py --json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import py_trees

from cell.clock import SimClock
from cell.tree.loader import load_tree
from cell.tree.node import TreeContext
from cell.tree.registry import NodeRegistry

REFERENCE_US_PER_NODE = {"py_trees_2.6": 15.5, "behaviortree_cpp_4.10": 0.31}


def shape(nodes: int, fanout: int = 10) -> list:
    """A nested list: each list is a Sequence, each None a leaf; exactly `nodes` nodes in all."""
    def build(budget: int) -> list:
        # this Sequence takes one node; share the rest among up to `fanout` children
        remaining = budget - 1
        children: list = []
        while remaining > 0:
            if remaining <= fanout - len(children) or remaining == 1:
                children.extend([None] * remaining)
                break
            share = min(remaining, max(2, remaining // (fanout - len(children)) if len(children) < fanout - 1
                                       else remaining))
            children.append(build(share) if share > 1 else None)
            remaining -= share
        return children
    return build(nodes)


def count(tree: list) -> int:
    return 1 + sum(1 if child is None else count(child) for child in tree)


def to_xml(tree: list) -> str:
    return "<Sequence>" + "".join("<AlwaysSuccess/>" if c is None else to_xml(c) for c in tree) + "</Sequence>"


def to_pytrees(tree: list, name: str = "s") -> py_trees.behaviour.Behaviour:
    children = [py_trees.behaviours.Success(name=f"{name}.{i}") if c is None else to_pytrees(c, f"{name}.{i}")
                for i, c in enumerate(tree)]
    return py_trees.composites.Sequence(name=name, memory=False, children=children)


def measure(tick, ticks: int) -> tuple[float, float]:
    for _ in range(min(50, ticks)):
        tick()
    samples = []
    clock = time.perf_counter_ns
    for _ in range(ticks):
        t0 = clock()
        tick()
        samples.append((clock() - t0) / 1000.0)
    samples.sort()
    return statistics.median(samples), samples[min(len(samples) - 1, int(0.99 * len(samples)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--ticks", type=int, default=0, help="ticks per measurement (default: by size)")
    args = parser.parse_args()
    registry = NodeRegistry.with_builtins()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for nodes in (10, 100, 1000):
            structure = shape(nodes)
            assert count(structure) == nodes, (count(structure), nodes)
            path = Path(tmp) / f"t{nodes}.xml"
            path.write_text(f'<root BTCPP_format="4"><BehaviorTree ID="B">{to_xml(structure)}</BehaviorTree></root>')
            tree = load_tree(path, registry, TreeContext(clock=SimClock()))
            assert len(tree.nodes) == nodes
            root = to_pytrees(structure)
            ticks = args.ticks or max(200, 200_000 // nodes)
            xml_med, xml_p99 = measure(tree.tick, ticks)
            pt_med, pt_p99 = measure(root.tick_once, ticks)
            assert tree.root.status.name in ("INVALID", "SUCCESS") and root.status == py_trees.common.Status.SUCCESS
            results.append({"nodes": nodes, "xml_us": round(xml_med, 2), "xml_p99_us": round(xml_p99, 2),
                            "pytrees_us": round(pt_med, 2), "pytrees_p99_us": round(pt_p99, 2),
                            "ratio": round(xml_med / pt_med, 3),
                            "xml_us_per_node": round(xml_med / nodes, 3),
                            "pytrees_us_per_node": round(pt_med / nodes, 3), "ticks": ticks})
    out = {"benchmark": "tick_overhead", "sizes": results, "reference_us_per_node": REFERENCE_US_PER_NODE,
           "target": "ratio <= 1.0", "python": sys.version.split()[0]}
    if args.json:
        print(json.dumps(out))
    else:
        for r in results:
            print(f"{r['nodes']:5d} nodes: cell {r['xml_us']:9.1f} us/tick ({r['xml_us_per_node']:.2f} us/node)  "
                  f"py-trees {r['pytrees_us']:9.1f} us/tick ({r['pytrees_us_per_node']:.2f} us/node)  "
                  f"ratio {r['ratio']:.3f}")
        print(f"reference per node: {REFERENCE_US_PER_NODE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
