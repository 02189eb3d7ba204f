# What one carriage move should be: the two functional constraints of the
# paper's Sec. 2.3 (amount and duration), the shaping method and the modes.
# Shared by srv/PlanMove and action/ExecuteMove.

# --- method names (field `method`) ---
string METHOD_PROPOSED=proposed              # Veciana & Cardona, input ii, eq. (12)
string METHOD_PROPOSED_I=proposed_i          # input i, eq. (11)
string METHOD_PROPOSED_ROBUST=proposed_robust  # single-mode design convolved with itself
string METHOD_PROPOSED_UNDAMPED=proposed_undamped  # damping ignored (zeta=0), eq. (38)
string METHOD_ZV=zv                          # positive ZV shaper (Singer & Seering)
string METHOD_ZV_NEGATIVE=zv_negative        # negative ZV shaper, P = 1 (Singhose et al. 1997), amplitudes 1, -2, 2 (Table 1)
string METHOD_ZV_NEGATIVE_UNITY=zv_negative_unity  # unity-magnitude negative ZV (UM-ZV), amplitudes 1, -1, 1
string METHOD_ZVD=zvd
string METHOD_EI=ei                          # extra-insensitive, 5 % tolerance
string METHOD_OAT=oat                        # OAT filter (Magee & Book)
string METHOD_UNSHAPED=unshaped              # the unshaped function alone (baseline)

# --- unshaped functions (field `unshaped`) ---
string UNSHAPED_VERSINE=versine              # eq. (26)
string UNSHAPED_DOUBLE_HARMONIC=double_harmonic  # eq. (27)
string UNSHAPED_TRAPEZIUM=trapezium          # 0.04 s slopes
string UNSHAPED_PULSE=pulse

# --- what the designed shape drives (field `use`, Sec. 3.1) ---
string USE_VELOCITY=velocity
string USE_ACCELERATION=acceleration
string USE_DISPLACEMENT=displacement

float64 distance           # [m] net carriage travel dy (use=velocity; use=acceleration with duration=0, Fig. 6); signed
float64 velocity_change    # [m/s] dy' over the move (use=acceleration only)
float64 duration           # [s] total duration t_f; 0 = derived (unshaped_duration > 0, or Fig. 6 design)
float64 unshaped_duration  # [s] t_a of the unshaped function; 0 = derived from duration (criterion ii)
string method              # one of METHOD_*; empty = proposed
string unshaped            # one of UNSHAPED_*; empty = versine
string use                 # one of USE_*; empty = velocity
float64[] mode_frequencies # [Hz] damped frequencies f_d per mode; empty = the shaper node's configured modes
float64[] damping_ratios   # [-] zeta per mode, in [0, 1); same length as mode_frequencies
float64 oat_delay          # [s] OAT filter time delay T; 0 = 0.2/f0 of the first mode
float64 sample_rate        # [Hz] trajectory sample rate; 0 = the shaper node's default (1000)
float64 start_position     # [m] carriage position at the start of the move (stroke check)
