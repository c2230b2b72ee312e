iwm_add_test(agent_model_test model_test.cpp LIBS iwm_agent TIMEOUT 120)
iwm_add_test(agent_learning_test learning_test.cpp LIBS iwm_agent TIMEOUT 900)
iwm_add_test(agent_golden_test golden_test.cpp LIBS iwm_agent TIMEOUT 60)
iwm_add_test(agent_test agent_test.cpp LIBS iwm_agent TIMEOUT 120)

iwm_add_test(agent_grad_reducer_test grad_reducer_test.cpp LIBS iwm_agent TIMEOUT 60)
iwm_add_test(agent_planner_test planner_test.cpp LIBS iwm_agent TIMEOUT 120)
iwm_add_test(agent_checkpoint_fuzz_test checkpoint_fuzz_test.cpp LIBS iwm_agent TIMEOUT 120)
