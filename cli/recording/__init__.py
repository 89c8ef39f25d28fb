"""Rerun recordings of runs (an entry-point module: only the CLI imports it).

Rerun is a sink: the run is simulated first, then whole series are sent with
`send_columns` on a sim-time timeline ("sim_time").  Series names carry their unit, as the
CSV columns do, so that the plot legends show it.  Layout:

    rig/<body>            world pose per tick (Transform3D), meshes static below it
    log_rig/quad          (replays) the logged attitude as a ghost of the body
    angles/<axis>[_ref | _measured | _log]_deg
    rates/<p|q|r>[_measured | _log]_dps
    rotors/omega<i>_cmd_rpm, rotors/omega<i>_actual_rpm
    torques/u_<axis>_nm, disturbance/torque_<axis>_nm, disturbance/rotor<i>_rpm
    faults/<name> (1 inside the fault's window), fault_evidence/<name> (text)

A compare's recording (`write_compare`) holds one tab per log under compare/logNN/: angles,
error, rotors, and the rig twice (rig/<body>: the model's attitude; log_rig/<body>: the logged
one, a grey ghost), on the "rig_log_time" timeline.

`LiveStream` sends the same entities to a running viewer while the run goes (`quad3dof run
--connect`): the loop's observer hands it the rows, and it sends the new ones in one batch
per entity every `LIVE_BATCH_S` of wall time; the .rrd is written at the end as without it.

Reproducible content: the recording id is derived from the run's name, seed and settings
(equal runs, equal ids; runs that differ in anything, e.g. two cells of a comparison run
in parallel, different ids); Rerun's wall-clock `log_time` timeline is switched off, so
the data holds only sim-time; blueprint views get ids derived from the recording id.
What still differs between two equal runs is Rerun's own bookkeeping: chunk and row ids
(time-based TUIDs), the blueprint store's id and the blueprint's `log_time`.
`tests/test_reproducible.py` compares the content with those excluded.

Modules: `layout` (views, line styles, ids), `runs` (run, comparison and tune recordings),
`compare` (a compare's tabs), `live` (streaming to a viewer)."""

from quad3dof.cli.recording.compare import COMPARE_BODIES, rig_poses, write_compare
from quad3dof.cli.recording.layout import recording_id
from quad3dof.cli.recording.live import LiveStream, viewer_address
from quad3dof.cli.recording.runs import write, write_comparison, write_tune

__all__ = ["COMPARE_BODIES", "LiveStream", "recording_id", "rig_poses", "viewer_address", "write", "write_compare",
           "write_comparison", "write_tune"]
