"""scripts/sass-loops.py on a hand-written nvdisasm -g listing: the loops, their sizes and lines."""

import importlib.util
import os

from conftest import ROOT

spec = importlib.util.spec_from_file_location("sass_loops",
                                              os.path.join(ROOT, "scripts", "sass-loops.py"))
sass_loops = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sass_loops)

# Two functions; the first has a loop at bvh.h:10-12 with one at bvh.h:11 inside it, and a
# forward branch that is not a loop.
LISTING = """
.text.kernel_a:
	//## File "/src/renderers/core/bvh.h", line 10
        /*0000*/                   MOV R1, c[0x0][0x28] ;
.L_x_1:
        /*0010*/                   IADD3 R2, R2, 0x1, RZ ;
	//## File "/src/renderers/core/bvh.h", line 11
.L_x_2:
        /*0020*/                   FADD R3, R3, R4 ;
        /*0030*/              @P0 BRA `(.L_x_2) ;
        /*0040*/              @P1 BRA `(.L_x_3) ;
	//## File "/src/renderers/core/bvh.h", line 12
        /*0050*/                   BRA `(.L_x_1) ;
.L_x_3:
        /*0060*/                   EXIT ;
.text.kernel_b:
        /*0000*/                   EXIT ;
"""


def test_loops_are_the_backward_branches_with_their_lines():
    functions = sass_loops.parse(LISTING)
    assert list(functions) == ["kernel_a", "kernel_b"]
    instructions, labels = functions["kernel_a"]
    assert len(instructions) == 7 and labels == {".L_x_1": 1, ".L_x_2": 2, ".L_x_3": 6}
    found = sass_loops.loops(instructions, labels)
    assert found == [(2, 3), (1, 5)]          # the inner loop first; the forward branch is none
    head, back = found[1]
    assert sass_loops.where(instructions[head][1], "/src") == "renderers/core/bvh.h:10"
    assert sass_loops.where(instructions[back][1], "/src") == "renderers/core/bvh.h:12"
    assert sass_loops.where(None, "/src") == "?"
    assert sass_loops.loops(*functions["kernel_b"]) == []
