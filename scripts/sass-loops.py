#!/usr/bin/python3
"""The loops of each kernel's SASS, with the source lines they came from.

A loop is a backward branch: its head is the branch target, its size the instructions from the
head to the branch. For two kernels compiled from the same source (cuda-bvh's specialised and
general kernels), the same loops at the same lines with different sizes say where their code
differs; sass-stats.sh gives the totals. The line information comes from -lineinfo, which every
CUDA target of raylab is built with.

Usage: scripts/sass-loops.py [OBJECT] [--kernel SUBSTRING ...]
  OBJECT: an object or executable with sm_90 code (default: the gpu preset's cuda_bvh.cu.o).
  Needs cuobjdump and nvdisasm on the PATH (the device has them; here, the nvidia-cuda-cuobjdump
  and nvidia-cuda-nvdisasm wheels carry them).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

DEFAULT_OBJECT = "build/gpu/renderers/CMakeFiles/raylab_cuda.dir/cuda/cuda_bvh.cu.o"
INSTRUCTION = re.compile(r"/\*([0-9a-f]+)\*/\s+(.*?);")
LINE = re.compile(r'//## File "([^"]+)", line (\d+)')
LABEL = re.compile(r"^\s*(\.L_x_\d+):")
BRANCH = re.compile(r"\bBRA\b.*?\((\.L_x_\d+)\)")


def disassemble(obj: str) -> str:
    """nvdisasm -g of every cubin in the object."""
    for tool in ("cuobjdump", "nvdisasm"):
        if not shutil.which(tool):
            sys.exit(f"sass-loops: {tool} not found on the PATH")
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["cuobjdump", "-xelf", "all", os.path.abspath(obj)], cwd=tmp, check=True,
                       capture_output=True)
        cubins = sorted(f for f in os.listdir(tmp) if f.endswith(".cubin"))
        if not cubins:
            sys.exit(f"sass-loops: no cubin in {obj}")
        return "\n".join(subprocess.run(["nvdisasm", "-g", "-c", os.path.join(tmp, c)],
                                        check=True, capture_output=True, text=True).stdout
                         for c in cubins)


def parse(text: str) -> dict[str, tuple[list[tuple[str, tuple[str, int] | None]], dict]]:
    """Per function: its instructions (text, source line) and its labels (name -> index)."""
    functions: dict = {}
    current = None
    line = None
    for raw in text.splitlines():
        if raw.startswith(".text."):
            current = raw[len(".text."):].rstrip(":")
            functions[current] = ([], {})
            line = None
            continue
        if current is None:
            continue
        instructions, labels = functions[current]
        if m := LABEL.match(raw):
            labels[m.group(1)] = len(instructions)
        elif m := LINE.search(raw):
            line = (m.group(1), int(m.group(2)))
        elif m := INSTRUCTION.search(raw):
            instructions.append((m.group(2).strip(), line))
    return functions


def where(line: tuple[str, int] | None, root: str) -> str:
    if line is None:
        return "?"
    path = os.path.relpath(line[0], root) if line[0].startswith(root) else line[0]
    return f"{path}:{line[1]}"


def loops(instructions, labels):
    """(head index, back-edge index) of every backward branch, outermost last."""
    found = []
    for i, (text, _) in enumerate(instructions):
        m = BRANCH.search(text)
        if m and m.group(1) in labels and labels[m.group(1)] <= i:
            found.append((labels[m.group(1)], i))
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("object", nargs="?", default=DEFAULT_OBJECT)
    parser.add_argument("--kernel", action="append", default=[],
                        help="only kernels whose mangled name contains this (repeatable)")
    parser.add_argument("--root", default=os.getcwd(), help="source paths shown relative to it")
    args = parser.parse_args()
    functions = parse(disassemble(args.object))
    for name, (instructions, labels) in functions.items():
        if args.kernel and not any(k in name for k in args.kernel):
            continue
        print(f"{name}: {len(instructions)} instructions")
        for head, back in loops(instructions, labels):
            print(f"  {back - head + 1:6d} instructions  [{head:5d}, {back:5d}]  head "
                  f"{where(instructions[head][1], args.root)}, back edge "
                  f"{where(instructions[back][1], args.root)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
