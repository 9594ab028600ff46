# Ground truth: every fault in the model, active or pending (onset_s after
# the current simulation time). Published with transient-local durability
# (reliable, keep last 1) at start and on every change, so a subscriber that
# asks for transient local gets the current set whenever it joins.
# header.stamp is the simulation time of the change.
std_msgs/Header header
Fault[] faults
