"""DNN models, the paper's system model, the task-assignment environment and GDM-MADDPG."""
