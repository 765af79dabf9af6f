"""PDL2 programs for a COMAU C5G: the compensated POS and JNTP arrays with $UFRAME."""
from __future__ import annotations

import numpy as np



def export_pdl(path, name, xyz_mm, joints_deg, orientation_deg, cnfg, uframe, what="compensated"):
    """A PDL2 program in the style of the thesis's Appendix A with the POS and JNTP arrays
    (`what` they are: compensated targets, planned measurement poses), visited in order;
    `cnfg` one string or one per pose. Written atomically."""
    from elmcal.io import write_text_atomic

    n = len(xyz_mm)
    E = np.broadcast_to(np.asarray(orientation_deg, float), (n, 3))  # one orientation or one per target
    u = ", ".join(f"{v:g}" for v in uframe)
    lines = [f"PROGRAM {name} &PA", "VAR vi_Idx : INTEGER", f"VAR wr_Pos : ARRAY[{n}] OF POSITION",
             f"VAR wr_JointPos : ARRAY[{n}] OF JOINTPOS FOR ARM[1]", "BEGIN", "  -- References",
             "  $TOOL := POS(0, 0, 0, 0, 0, 0, '')", "  $BASE := POS(0, 0, 0, 0, 0, 0, '')",
             f"  $UFRAME := POS({u}, '')", f"  -- {what}: cartesian (elmcal)"]
    C = [cnfg] * n if isinstance(cnfg, str) else list(cnfg)
    for i, (p, e, c) in enumerate(zip(xyz_mm, E, C), 1):
        lines.append(f"  wr_Pos[{i}] := POS({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}, {e[0]:g}, {e[1]:g}, {e[2]:g}, '{c}')")
    lines.append(f"  -- {what}: joints (elmcal)")
    for i, q in enumerate(joints_deg, 1):
        lines.append(f"  JNT(wr_JointPos[{i}], " + ", ".join(f"{v:.3f}" for v in q) + ")")
    lines += [f"  FOR vi_Idx := 1 TO {n} DO", "    MOVE TO wr_JointPos[vi_Idx]", "    DELAY 500", "  ENDFOR",
              f"END {name}"]
    write_text_atomic(path, "\n".join(lines) + "\n")
