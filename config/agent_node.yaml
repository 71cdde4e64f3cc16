# Parameters of the agent node (`ros2 run gridnav_agent agent`).
/agent:
  ros__parameters:
    mode: infer               # infer: act greedily with `policy`; train: online ε-greedy Q-learning;
                              # follow: ε-greedy with a fleet learner's newest weights (docs/fleet.md)
    policy: ""                # checkpoint to act with / to start learning from ("" in train mode: random weights;
    state: ""                 # the state layout the graph gives: overhead | onboard; "": what the policy reads
                              # in follow mode: wait for the learner's)
    preset: fast              # learner preset (agent.yaml) for random weights and for the learning numbers
    run_dir: runs/online      # train mode: checkpoints/ and policy.pt go here
    state_timeout: 0.5        # s: a grid state older than this is never acted on
    move_timeout: 15.0        # s: give up waiting for /move_done after this long (e.g. the port dropped)
    state_delay: 0.1          # s: a state published sooner after /move_done may show the robot still moving
                              # (a camera frame period plus the image pipeline; /grid_state has no time stamp)
    # train mode only:
    epsilon_start: 0.1        # exploration at the first real episode
    epsilon_end: 0.02
    epsilon_decay_episodes: 200
    lr: 0.0                   # learning rate; 0 = the preset's
    batch_size: 64
    buffer_size: 50000
    learning_starts: 100      # real transitions before the first gradient step
    updates_per_move: 8       # gradient steps per real transition (real data is expensive, updates are cheap)
    checkpoint_every: 50      # real training episodes between checkpoints
    seed: 0
    device: cpu
    threads: 1                # torch threads: the network is small and the cores are shared
    # follow mode: the exploration numbers above apply, the learning ones do not (the learner learns).
    learner_namespace: "/"    # namespace of the fleet learner: its weights come on <it>/learner/weights
    diagnostics_period_s: 1.0 # s between two /diagnostics reports (mode, episode, state-to-action time); 0 = none
