# Parameters of the fleet learner (`ros2 run gridnav_agent learner`, docs/fleet.md).
# One learner learns from the real transitions of several robots, each robot's graph under its
# own namespace on one ROS domain, and broadcasts its newest weights on /learner/weights to the
# agents in follow mode. The learning numbers default to the fine-tuning settings of the
# transfer experiment (docs/results/transfer): Adam at 1e-4, 4 gradient steps per real move.
/learner:
  ros__parameters:
    robots: [robot1]          # namespaces of the robots' graphs ("/" = the root namespace)
    policy: ""                # start weights (the simulator's policy.pt); "" = random weights of `preset`;
                              # a learner's own policy.pt continues its run and version count
    preset: fast              # learner preset (agent.yaml): the network for random weights, the learning numbers
    run_dir: runs/fleet       # policy.pt and checkpoints/ go here
    lr: 0.0001                # learning rate (0 = the preset's); 1e-4 fine-tunes the simulator's weights
    batch_size: 64
    buffer_size: 50000        # replay capacity in transitions, shared by every robot
    learning_starts: 100      # real transitions before the first gradient step
    updates_per_move: 4       # gradient steps per real (training) transition, from whichever robot
    checkpoint_every: 50      # training episodes (all robots) between checkpoints; 0 = on exit only
    publish_period: 1.0       # s: at most one weights broadcast per period, when there were updates
    robot_timeout: 30.0       # s: a robot silent this long with a half episode held has that half learned
    start_learning: true      # false: frozen (nothing learned) until learner/set_learning true; `fleet --measure`
                              # starts it so, so the episodes the robots play before its first block are not learned
    seed: 0
    device: cpu
    threads: 1                # torch threads (the cores are shared with the robots' graphs)
    diagnostics_period_s: 1.0 # s between two /diagnostics reports (version, updates, absent robots); 0 = none
