# One transition of the exploration state machine of Fox et al. 2012, section II-C,
# with the whisker contacts that caused it.

std_msgs/Header header            # stamp: time of the transition

uint8 FWD_1 = 0                   # drive forward at the fast speed until a contact
uint8 HIT_1 = 1                   # first whisker contact
uint8 FWD_2 = 2                   # creep forward until a second whisker contacts
uint8 HIT_2 = 3                   # a second, different whisker contacted
uint8 ABORT = 4                   # strain passed the safety threshold (or a bump)
uint8 BACK = 5                    # reverse away from the contact
uint8 TURN = 6                    # turn on the spot by a random angle
uint8 STOPPED = 7                 # halted: sensing is missing or the node is shutting down

uint8 previous_state
uint8 state
string previous_state_name
string state_name
uint32 step                       # index of the FSM step that starts with this transition
string reason                     # human-readable cause, e.g. "whisker 1 strain 42.0 > 20.0"
bool[] contact                    # per whisker: strain above the contact threshold at transition
float32[] strain_magnitude        # [microstrain] per whisker: |(horizontal, vertical)| at transition
