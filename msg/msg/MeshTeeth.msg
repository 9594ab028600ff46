# The tooth pairs in contact at one mesh (1 or 2, as the contact ratio
# allows), from the tooth-index kinematics. Indices are 0-based.
uint8 SUN_PLANET=0
uint8 RING_PLANET=1
# SUN_PLANET or RING_PLANET.
uint8 mesh
# The planet of the mesh.
uint32 planet
# Pair k in contact: tooth gear_tooth[k] of the sun (SUN_PLANET) or of the
# ring (RING_PLANET) against tooth planet_tooth[k] of the planet.
uint32[] gear_tooth
uint32[] planet_tooth
