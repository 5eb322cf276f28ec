# Consecutive GenerationReports of one run, as their serialized bytes: what an optimiser published
# on ~/generation, published again on ~/generation_batch for recorders. One sample carries every
# report of up to 0.05 s (or about 64 KB), so recording costs the optimiser one DDS delivery per
# batch instead of one per report. A batch is published only while a subscriber is matched; the
# reports published before that are on the optimiser's ~/get_reports.
# The run id of every report in the batch.
string run_id
# Each report's header stamp in nanoseconds since the epoch, in publication order.
int64[] stamps
# Each report's length in bytes within data, in the same order.
uint32[] sizes
# The reports' CDR serialization as published on ~/generation (encapsulation header included),
# concatenated.
uint8[] data
