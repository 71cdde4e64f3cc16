"""gridnav_agent: the learning side. ``presets`` (the learners' numbers, typed), ``networks``,
``replay``, ``learner`` (ε-greedy DQN), ``trainer`` and ``evaluate`` (on the batched
simulator), ``checkpoint`` and ``policy`` (saving and loading), ``online`` (the agent node's
logic), and the nodes ``trainer_node`` and ``agent_node`` (which never imports the simulator);
``reproduce`` reruns the paper's Tables II-IV."""
