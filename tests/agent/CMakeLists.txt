iwm_add_test(agent_model_test model_test.cpp LIBS iwm_agent TIMEOUT 120)
