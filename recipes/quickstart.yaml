# Quickstart (`make train`): GN-MADDPG on Cooperative Navigation (simple_spread) with 3 agents and
# the tuned settings of recipes/spread_tuned.yaml (docs/results.md, issue 22): the local view for
# the policies and TD3's critics, on the quickstart's schedule (260k frames, about
# 8 minutes on 2 CPU cores). Each critic sees its own observation and action and the GN embedding
# E_i of all agents' node states; the GN module is trained with the critics. The same schedule
# with openai/maddpg's settings is recipes/quickstart_paper.yaml.
extends: spread_tuned
