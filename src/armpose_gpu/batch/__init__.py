"""``armpose-gpu batch``: an archive of recordings matched in chunks on Ray workers (docs/batch.md).

manifest (the sessions, checked before any work), frames (a chunk's frames from the middle of its
videos), chunks (the plan, the records on disk, how chunks join into one run), worker (a Ray
actor's matching), dispatch (the tasks on the workers: retries, replaced workers, fix-ups), job
(the driver: records, joins, the outputs and the report).
"""
