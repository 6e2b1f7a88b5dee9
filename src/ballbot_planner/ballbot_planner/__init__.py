"""Shape trajectory planner with a direct-collocation baseline, motion primitives and policies, policy trees and the motion-policy navigator."""
