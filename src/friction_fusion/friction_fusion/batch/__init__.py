"""``friction_fusion batch``: the offline pipeline over many drives and parameter sweeps on Dask.

One module per job: :mod:`.sweep` (sweep keys, their points, the parameter document of each),
:mod:`.plan` (drives x points -> tasks, output layout, resume), :mod:`.task` (one drive on a
worker: ``offline`` into its output, ``evaluate``, completion marker), :mod:`.summary` (rows and
``summary.csv``), :mod:`.cluster` (a localhost LocalCluster or an existing scheduler, tasks
submitted and gathered), :mod:`.cli` (the command).
"""
