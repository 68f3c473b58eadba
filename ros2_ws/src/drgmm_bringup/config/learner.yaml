# learner_node parameters (drgmm_ros/learner_node.py). All are read-only at run time: edit and restart.
# Services beside the topics: ~/submit_reward (drgmm_interfaces/srv/SubmitReward, the reward topic with an answer)
# and ~/save (std_srvs/Trigger: out_dir/model_current.npz and out_dir/learner_state.json, atomically), e.g.
#   ros2 service call /learner_node/save std_srvs/srv/Trigger
# Override on the command line, e.g.
#   ros2 run drgmm_ros learner_node --ros-args --params-file learner.yaml -p model_path:=/path/to/model.npz
/**/learner_node:
  ros__parameters:
    # start model (.npz from `drgmm fit` / DrGmmModel.save); required. A newer model in out_dir wins on restart.
    model_path: ""
    # journal (journal.jsonl) and versioned models model_v{N}.npz; keep it to resume after a restart. Policies need
    # not see it: each version is announced on drgmm/model with the file's bytes and sha256 (and this path, for
    # policies that share this filesystem)
    out_dir: "~/.ros/drgmm_learner"
    # rewarded rollouts per policy update, [1, 100000]
    batch_size: 10
    # factor on the old model's counts in the RWR-GMM update, (0, 1]
    forgetting: 0.8
    # KL bound of the REPS weights, [1e-6, 100]
    epsilon: 0.5
    # REPS of the update, one of: global (one over the batch, Algorithm 1), per_component (one per mixture
    # component over the rollouts it produced: a component's rollouts are compared among themselves)
    reps: "global"
    # what an update re-estimates, one of: joint (every component's weight, mean and covariance over
    # [context; latent], Algorithm 1), conditional_mean (the components' latent intercepts only: batches smaller
    # than the joint dimension; docs/learning.md)
    scope: "joint"
    # how rewards are credited, one of: episode (each rollout by its whole reward, Algorithm 1), terms (each reward
    # term to the part of the motion it measured: needs scope conditional_mean and rewards that carry their terms,
    # as the simulated executor's do; a batch with a bare reward is credited by episode; docs/learning.md)
    credit: "episode"
    # keep-last depth of the RELIABLE rollout/reward subscriptions and of the ack publisher, [1, 1000000]
    qos_depth: 1000
    # seconds between periodic status messages on /diagnostics, [0.05, 3600]
    status_period: 1.0
    # seconds between a complete batch and its update; 0 in normal use (fault-injection tests), [0, 3600]
    update_delay: 0.0
    # topics of the rollouts and of their rewards (relative: in the node's namespace); one learner serving several
    # robots lists each one's, e.g. ["/arm1/drgmm/rollout", "/arm2/drgmm/rollout"]
    rollout_topics: ["drgmm/rollout"]
    reward_topics: ["drgmm/reward"]
