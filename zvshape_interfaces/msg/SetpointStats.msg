# Timing statistics of one streamed move (player side and receiver side).
uint64 planned             # [-] setpoints in the trajectory
uint64 sent                # [-] setpoints published
uint64 late                # [-] published more than the late threshold after their deadline
uint64 missed              # [-] never published because their deadline had passed (skipped)
uint64 received            # [-] setpoints received by the rig (0 if unknown)
uint64 missing             # [-] setpoints the rig had to hold (sequence gaps or not arrived)
float64 mean_period        # [s] mean interval between publications
float64 p99_period_error   # [s] 99th percentile of |period - nominal period|
float64 max_lateness       # [s] largest publication time minus deadline
