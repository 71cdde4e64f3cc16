# Learner presets of gridnav_agent. The trainer's run settings (scenario,
# budget, run_dir...) are ROS parameters in trainer.yaml; these are the
# learning algorithm's numbers. Each one the paper leaves open carries the
# reason it was chosen; they are the same for every table.
presets:
  paper:
    # Section III.C, exactly as written: 240-164-150-8, ReLU after each hidden
    # layer, dropout 0.2, linear output, RMSProp, mean-squared error.
    network: {type: mlp, hidden: [164, 150], dropout: 0.2}
    optimizer: rmsprop
    loss: mse
    double: false               # plain max over Q(s', .) as in eq. 4
    # Left open by the paper, chosen by measurement (docs/results/tuning.md), the same for every table:
    lr: 0.0005                  # the first value tried, not tuned
    gamma: 0.9                  # paths are under 15 moves; a lower gamma and a faster target sync shrink the
                                # overestimate of a wall-bump self-loop sooner (fixed layouts solved by 1k
                                # episodes: 7/10 at gamma 0.95 with sync 500, 10/10 at 0.9 with sync 100)
    target_update: 100          # a target network (Mnih et al., the paper's [25]), synced every 100 steps
    batch_size: 128             # Algorithm 1 line 9 (Table IV random, 100k: 95.0% with batch 128 + sync 100,
                                # 93.9% with batch 64 + sync 50)
    buffer_size: 100000         # about 15k episodes of experience
    learning_starts: 1000       # transitions before the first update
    n_envs: 16                  # games played side by side in the batched simulator
    updates_per_step: 0.25      # one gradient step per 4 transitions: Table IV's 100k episodes in < 10 min
    grad_clip: 10.0
    epsilon: {start: 1.0, end: 0.05, decay_fraction: 0.1}  # linear in episodes over the first 10% of the budget
  fast:
    # Anything that learns faster and better, chosen by measurement (docs/results/tuning.md).
    # An MLP over a window of the grid on the agent: an obstacle one cell ahead is the same input
    # wherever the robot stands and however big the arena is, so one lesson holds in every cell
    # and one policy serves every arena size (docs/results/arena_sizes.md). The window looks 15
    # rows ahead (the goal is always north) and 3 behind, 5 columns each side; cells beyond the
    # arena read as wall. 3 seeds at 500 episodes: a centred 11x11 window 99.9%, ratio 1.078;
    # this one 99.9%, ratio 1.054 (gamma 0.95); trained on 6x8..16x20 it is >= 99.5% on all.
    network: {type: ego_window, window: [19, 11], rows_behind: 3, hidden: [256, 256], dueling: true}
    optimizer: adam
    fused_adam: true            # the same Adam step in one kernel: 4.7 -> 3.4 ms per update here
    # Mean-squared error: a move beside a block that ends in a collision one time in twenty has a
    # TD target of -25 then and about +10 otherwise; Huber (beyond an error of 1 it counts every
    # error alike) learned nearly the typical outcome of such a move, not its expected one, so the
    # robot's risks below did not show in the policy (heading bridge in the abstraction: 93.5%
    # with Huber, 97.0% with MSE, docs/results/tuning.md "fourth round").
    loss: mse
    double: true                # Double DQN: less optimistic max over Q(s', .)
    lr: 0.001
    gamma: 0.85                 # per unit of path length (below); 8 seeds at 500 episodes: ratio 1.013 (0.85), 1.018 (0.9)
    # With one gamma per move the goal's +25 is discounted once per move, so fewer moves beat a
    # shorter path (the ratio stayed at 1.03); a move's discount is gamma^length instead.
    discount_by_length: true
    # The policy tested and saved is the Polyak-averaged target network: the online net's greedy
    # paths flip between near-equal moves from one update to the next.
    policy_from_target: true
    target_update: 250          # (unused: the Polyak target below replaces the sync)
    target_tau: 0.005           # target network = slow average of the online one, updated every step
    batch_size: 128
    buffer_size: 100000
    learning_starts: 300        # transitions before the first update: learning starts in the first seconds
    n_envs: 32
    updates_per_step: 0.5       # one gradient step per 2 transitions while it learns ...
    later_updates: {after_episodes: 1000, updates_per_step: 0.05}   # ... and 10x fewer once it is good
    grad_clip: 10.0
    mirror: true                # each move is also learned mirrored left to right (the world is symmetric)
    # Eq. 6 pays +25 flat for entering the goal, so a diagonal last move ties a straight one;
    # the learner also charges the last move its length, so the shortest path wins the tie.
    charge_goal_move: true
    epsilon: {start: 1.0, end: 0.02, decay_episodes: 250}   # whatever the budget: 500 episodes is the goal
    # Robot-ready (docs/results/transfer): the policy is for a round robot that drifts, not for the
    # grid world's point. It trains and tests with the corner-aware rule (a diagonal beside an
    # obstacle is a collision, as it is for the robot's footprint), and half of its training games
    # move as the physical arena model's robot does with the paper's bridge (aim: heading), by the
    # numbers measured in config/robot_moves.yaml: off-centre, now and then one cell aside or
    # short, a side scraped after drift. The heading bridge's moves are the harder of the two (its
    # drift adds up from move to move; the centring bridge's does not), so a policy trained on them
    # serves both. The other half keep the grid world's own moves: trained on robot moves alone
    # the policy looped in the grid world, where nothing drifts (98.5% there, 1.4% timeouts).
    diagonal_past_obstacle: collide
    robot_moves: heading
    robot_moves_share: 0.5
  onboard:
    # The fast preset's learner for a robot that sees only what its own camera has shown it
    # (config/onboard.yaml; docs/agent.md, "The on-board preset"). Its network reads the
    # on-board state: the fast window with a fourth plane, unseen, so it keeps the window's
    # any-arena property. It trains in the on-board world (turn, look, drive), learning what
    # committing to a heading brings from what is known (the simulator as its own model).
    # Train it on 1..24 obstacles (trainer -p max_obstacles:=24) for the trainer's 20,000
    # episodes: docs/results/onboard.md (on 1..8 only it times out in 1.3% of the dense layouts).
    network: {type: onboard_window, window: [19, 11], rows_behind: 3, hidden: [256, 256], dueling: true}
    optimizer: adam
    fused_adam: true
    loss: huber
    double: true
    lr: 0.001
    gamma: 0.85
    discount_by_length: true
    policy_from_target: true
    target_update: 250          # (unused: the Polyak target below replaces the sync)
    target_tau: 0.005
    batch_size: 128
    buffer_size: 100000
    learning_starts: 300
    n_envs: 32
    updates_per_step: 0.5
    later_updates: {after_episodes: 1000, updates_per_step: 0.05}
    grad_clip: 10.0
    mirror: true
    charge_goal_move: true
    epsilon: {start: 1.0, end: 0.02, decay_episodes: 250}
