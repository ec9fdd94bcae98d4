"""``--policy.compile_model=true`` under SDN: what each family runs compiled, and one real compile (tiny PI0)
whose step equals the eager one and compiles once per shape."""

import logging
from types import SimpleNamespace

import torch
from test_policies import load, observation
from torch._dynamo.eval_frame import OptimizedModule
from torch._dynamo.utils import counters

from lerobot_sdn.plumbing.compile import CompiledSampler, for_compile_model

SDN4 = ("--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2")
COMPILE = ("--compile_model=true", "--compile_mode=default")  # lerobot's max-autotune takes minutes on a CPU


def compiled_graphs() -> int:
    return counters["stats"]["unique_graphs"]


def test_compile_model_off_or_absent_changes_nothing(tiny_checkpoints, tiny_xvla):
    pi0, _ = load(tiny_checkpoints["pi0"], *SDN4)
    xvla, _ = load(tiny_xvla, *SDN4)  # lerobot's X-VLA config has no compile_model
    for policy in (pi0, xvla):
        sampler = policy.sdn_runner.sampler
        assert for_compile_model(sampler, policy.config) == (sampler, None)


def test_diffusion_policy_keeps_lerobots_compiled_unet(tiny_diffusion):
    policy, _ = load(tiny_diffusion["DDIM"], *SDN4, *COMPILE)
    assert isinstance(policy.diffusion.unet, OptimizedModule)  # lerobot compiled it when building the model
    sampler = policy.sdn_runner.sampler
    chosen, description = for_compile_model(sampler, policy.config)
    assert chosen is sampler and "lerobot compiled DiffusionModel.unet" in description


def test_a_self_integrating_sampler_without_a_lerobot_compiled_module_runs_eager():
    class OwnLoop:
        def integrate(self, prefix, noise, *, inference_delay, prev_chunk_left_over, execution_horizon):
            return noise

    sampler = OwnLoop()
    config = SimpleNamespace(compile_model=True, compile_mode="default", type="groot")
    chosen, description = for_compile_model(sampler, config)
    assert chosen is sampler and "runs eager" in description


def test_guided_methods_run_eager_and_say_so(tiny_checkpoints, caplog):
    policy, cfg = load(tiny_checkpoints["pi0"], *SDN4, *COMPILE, "--sdn.method=cfg")
    graphs = compiled_graphs()
    with caplog.at_level(logging.INFO, logger="lerobot_sdn"):
        policy.sdn_step(observation(tiny_checkpoints["pi0"], cfg))
        policy.sdn_step(observation(tiny_checkpoints["pi0"], cfg))
    assert compiled_graphs() == graphs
    assert caplog.text.count("sdn.method='cfg' runs eager although compile_model=true") == 1


def test_compiled_sdn_step_equals_eager_and_compiles_once_per_shape(tiny_checkpoints, caplog):
    folder = tiny_checkpoints["pi0"]
    eager, cfg = load(folder, *SDN4)
    compiled, _ = load(folder, *SDN4, *COMPILE)
    batch = observation(folder, cfg)
    noises = torch.randn(2, 2, 4, cfg.chunk_size, cfg.max_action_dim, generator=torch.Generator().manual_seed(4))
    graphs = compiled_graphs()
    steps = []
    with caplog.at_level(logging.INFO, logger="lerobot_sdn"):
        for noise in noises:  # through lerobot's entry point, under its no_grad
            compiled.predict_action_chunk(dict(batch), noise=noise)
            steps.append(compiled.last_sdn_step)
    assert isinstance(compiled.sdn_runner._compiled, CompiledSampler)  # noqa: SLF001
    assert "SDN compiles its own prefix (PI0CandidateSampler.encode) and denoising step" in caplog.text
    # one graph for the prefix, one for the velocity; the second step (same B, N) reran them
    assert compiled_graphs() == graphs + 2
    for step, noise in zip(steps, noises, strict=True):
        eager.predict_action_chunk(dict(batch), noise=noise)
        reference = eager.last_sdn_step
        torch.testing.assert_close(step.positives, reference.positives, atol=1e-4, rtol=1e-3)
        torch.testing.assert_close(step.negatives, reference.negatives, atol=1e-4, rtol=1e-3)
        assert torch.equal(step.selection.index, reference.selection.index)
