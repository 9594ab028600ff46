# Ground truth: the tooth pairs in contact at every mesh at header.stamp,
# one entry per mesh in model order: for planet j (0-based), meshes[2 j] is
# its sun-planet mesh and meshes[2 j + 1] its ring-planet mesh.
std_msgs/Header header
MeshTeeth[] meshes
