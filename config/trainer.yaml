# Parameters of the trainer node (`ros2 run gridnav_agent trainer`). Override
# on the command line, e.g.
#   ros2 run gridnav_agent trainer --ros-args -p scenario:=dynamic-dynamic \
#     -p obstacles:=random -p episodes:=20000 -p preset:=fast -p run_dir:=runs/x
# or with --params-file. The learning algorithm's numbers are in agent.yaml.
/trainer:
  ros__parameters:
    scenario: dynamic-dynamic   # fixed-fixed | fixed-dynamic | dynamic-dynamic (Tables II, III, IV)
    obstacles: random           # 2, 4, 6, 8 ... or random (1..8 for every layout)
    episodes: 20000             # training budget in episodes (the paper's "epochs")
    preset: fast                # learner preset of agent.yaml: paper | fast | onboard
    run_dir: runs/fast          # where policy.pt, checkpoints, metrics.csv, tensorboard/ and accuracy.png go
    seed: 0                     # seeds the learner and the training layouts
    layout_seed: 0              # what the fixed-* scenarios keep fixed
    device: cpu                 # cpu | cuda
    threads: 1                  # torch threads (1 keeps small updates steady on 2 cores)
    test_episodes: 1000         # test episodes per evaluation (seeds never used in training)
    eval_every: 1000            # episodes between evaluations (each saves a checkpoint); 0: at the end only
    checkpoint_every_s: 30.0    # seconds between saves of checkpoints/latest.pt besides evaluations (a kill loses less)
    resume: ""                  # checkpoint to continue from; "auto" = run_dir/checkpoints/latest.pt
    tensorboard: true           # write TensorBoard events under run_dir/tensorboard
    progress_interval: 1.0      # seconds between progress messages on /trainer/progress
    diagonal_past_obstacle: ""  # pass | collide: may a diagonal pass an obstacle's corner? "" = the preset's, else
                                # gridnav.yaml's (pass)
    robot_moves: ""             # heading | cell_centre: train with moves that end as the physical robot's do with
                                # that bridge (config/robot_moves.yaml); "" = the preset's; none = grid-world moves
    max_obstacles: 0            # obstacles=random draws 1..max_obstacles; 0 = gridnav.yaml's (8); 24 = three
                                # times the paper's density (the onboard preset's training: docs/results/onboard.md)
    train_sizes: ""             # arenas to train on, "6x8,8x10,..." (rows x cols); "" = gridnav.yaml's only.
                                # Several sizes need a network that serves any arena (the fast preset's);
                                # tests stay on gridnav.yaml's arena. Results: docs/results/arena_sizes.md
