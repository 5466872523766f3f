"""TensorDict key names, defined once. TorchRL's own keys ("action", "reward", "done", ...) are used as they are."""

from __future__ import annotations

# raw state emitted by GraspEnv (world frame unless stated)
QPOS = "qpos"  # (C,) actuated joint angles
JOINT_TARGET = "joint_target"  # (C,) the joints' position targets (what the controller drives toward; in contact
# the measured joints lag them). An adapter taken here (`AdapterTransform(qpos_key=JOINT_TARGET)`) maps key point
# displacements onto the change the env adds to these targets
BASE_POS = "base_pos"  # (3,) the hand's root link position
BASE_QUAT = "base_quat"  # (4,) the hand's root link orientation, x y z w
OBJECT_POS = "object_pos"  # (3,) the object's centre of mass
OBJECT_QUAT = "object_quat"  # (4,) x y z w
SCENE_POINTS = "scene_points"  # (Ns, 3) object + table points
SCENE_IS_OBJECT = "scene_is_object"  # (Ns,) bool: the point is on the object (b_s)
NEAR_CONTACT = "near_contact"  # (K+1,) per component: hand points within the near-contact distance of the object
INNER_CONTACT = "inner_contact"  # (K+1,) the same, counting only the inner side (a_g > 0)
COLLISION = "collision"  # (K+1,) bool per component: it penetrates the object
STEP_COUNT = "step_count"  # (1,) steps taken this episode

# episode outcome, emitted every step (zeros until the episode stops)
REWARD_TERMS = "reward_terms"  # (K+2,) [grasp, reach_0 (palm), reach_1, ..., reach_K]
STOPPED = "stopped"  # (1,) bool: the stop rule fired and the lift test ran
SUCCESS = "success"  # (1,) bool: the lift test passed
Q1 = "q1"  # (1,) generalized Q1 of the closed grasp
OBJECT_LOST = "object_lost"  # (1,) bool: the object blew up, sank through the table or left it
SCENE_NORMALS = "scene_normals"  # (Ns, 3) unit outward normals of the scene points

# the depth camera (emitted by GraspEnv when it is given a CameraConfig)
DEPTH = "depth"  # (H, W) metres along the optical axis, 0 where nothing is hit
SEGMENTATION = "segmentation"  # (H, W) int8: SEG_NONE, SEG_TABLE, SEG_OBJECT, SEG_HAND
CAMERA_INTRINSICS = "camera_intrinsics"  # (3, 3) pinhole K
CAMERA_POSE = "camera_pose"  # (4, 4) camera to world, OpenCV axes (+z optical axis, +y down)
SEG_NONE, SEG_TABLE, SEG_OBJECT, SEG_HAND = 0, 1, 2, 3

# written by the transforms (crossgrasp.transforms)
S_KEY = "s_key"  # (6(K+1),) [r, p_0, p_1^0, p_1^1, ...]: hand rotation vector, then key points in the hand frame
KEY_POINTS = "key_points"  # (2K+1, 3) key points in the hand frame (p_0 = 0)
HAND_POINTS = "hand_points"  # (Nh, 3) posed hand surface points, world frame
HAND_NORMALS = "hand_normals"  # (Nh, 3) their outward normals, world frame
HAND_COMPONENT = "hand_component"  # (Nh,) int64: 0 = palm, k = finger k
HAND_SIDE = "hand_side"  # (Nh,) a_g = rest-pose normal . d_up (> 0: the inner, palm side)
PALM_FRAME = "palm_frame"  # (4, 4) the hand frame moved to the palm centre, in the world
IBS = "ibs"  # (n, F) IBS points x features (crossgrasp.geometry.ibs.ibs_features)
IBS_POINTS = "ibs_points"  # (n, 3) the IBS points, world frame (IBSTransform(points=True))
IBS_VALID = "ibs_valid"  # (1,) bool: False when no IBS exists (features are then zeros)
IBS_NEAR_CONTACT = "ibs_near_contact"  # (K+1,) int64 IBS near-contact counts per component
IBS_INNER_CONTACT = "ibs_inner_contact"  # (K+1,) int64 the same on the inner side
IBS_COLLISION = "ibs_collision"  # (K+1,) bool per component
CONTACT_MAP = "contact_map"  # (n, F) object or gripper contact map, the IBS feature layout

# written by the critic (crossgrasp.models.make_critic(reach_head=True))
REACH_VALUE = "reach_value"  # (1,) the one-step reaching part of Q(s, a), beside "state_action_value"

# written inside a SAC update (crossgrasp.training.loss): an IBS encoder's embeddings of an observation
IBS_LOCAL = "ibs_local"  # (K+1, d_model) one embedding per hand component (the local PointNets)
IBS_GLOBAL = "ibs_global"  # (d_model,) the global PointNet's embedding
TRUNK_TOKENS = "trunk_tokens"  # (2K + 2, d_model) the actor's tokens after its transformer (sac.ibs_encoder: trunk)
CRITIC_IBS_EMBEDDINGS = "critic_ibs_embeddings"  # (num critics, ...) {IBS_LOCAL, IBS_GLOBAL} of each critic's own
# encoder, detached: what ImmediateReachSACLoss's critic loss keeps for its actor loss (inside one forward only)
