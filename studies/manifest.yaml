# The studies and tools' results that benchmarks/summarize.py renders, one entry each:
#   name      the study (`make study NAME=<name>` reruns its command)
#   title     its heading on its page
#   page      its results page, docs/results/<page>.md (pages: below)
#   question  what it asks; answer: what the table says, in words (no figure typed here: figures come only
#             from the results files, through the render function)
#   command   the command(s) that wrote its results, as the results files record them (`python` runs with the
#             checkout's interpreter; $DVS128_ROOT is the folder of the DVS128 recordings)
#   data      the data it needs
#   results   the files of benchmarks/results/ it reads (tests/test_results.py checks this list)
#   render    the block function of benchmarks/summarize.py (args, kwargs) that renders its table, or a list
#   readme    the README block it also fills (`<!-- NAME-RESULT -->`), with the function's kwargs there
pages:
  nmnist:
    title: N-MNIST
    intro: The VTN of `configs/nmnist.yaml` and the changes tried on it, then R3D-18 at the same recipe. Choices are
      made on the development split (`--dev`), never on the held-out ids; each results file says which config it ran.
  dvs128:
    title: DVS128 recordings, leave-one-recording-out
    intro: '`configs/folder.yaml` on eight real DVS128 recordings of three classes, cut into windows: each fold trains
      on seven recordings and tests the eighth. `DVS128_ROOT` is the folder of those recordings (not shipped). Screens
      of a few folds (`--only-folds`) are not leave-one-recording-out figures.'
  lec:
    title: The event-contrastive loss (L_EC)
    intro: 'Eq. 2 of the paper (`loss_variant: paper`) and its other forms against cross-entropy alone (`alpha = 0`),
      paired by seed (and fold).'
  accuracy-latency:
    title: Accuracy against latency
    intro: Every model of the latency table trained on the same data with the same budget (`configs/accuracy_latency/`),
      tested over seeds, and timed with the paper's protocol at its input size.
  speed:
    title: Speed
    intro: The measuring tools of `make bench` and `make demo`, on the machine each results file names.
  protocols:
    title: The paper's protocols and what of them is measured
    intro: The paper's accuracy protocols need its data sets and a GPU; the figures labelled reported are the paper's.
      What this machine measures instead is the second table.
  fuzzing:
    title: Reader fuzzing
    intro: Corrupted copies of real files fed to every reader, whole and in chunks, each in a child process with a memory
      and time limit.
studies:
- name: demo
  title: The two commands of `make demo`
  page: speed
  question: How long do `make demo`'s two commands take, and what does the small VTN reach on unseen synthetic recordings?
  command: python benchmarks/demo.py
  data: 'none: the synthetic gestures are simulated on first use'
  results:
  - demo.json
  - demo_confusion_matrix.csv
  render:
    function: demo
  answer: The fit and the test together take the time above on this CPU, with no download; the test accuracy is on recordings
    the fit never saw.
  readme:
    marker: DEMO
- name: binning
  title: Binning events into frames
  page: speed
  question: How fast is the package's binning of events into frames against tonic's, and is its output the same?
  command: python benchmarks/binning.py
  data: 'none: the events are generated'
  results:
  - binning.json
  render:
    function: binning
  answer: The table gives each method's speed against tonic's on this machine; the line above it says whether the frames
    are identical to tonic's.
- name: streaming
  title: Streaming decisions on real recordings
  page: speed
  question: Which backend and mode of `eventtransact stream` makes decisions fastest on this CPU, and does any keep up
    in real time?
  command: python benchmarks/streaming.py --whole --compile
  data: 8 DVS128 recordings of walking, standing_up and clamp (not shipped)
  results:
  - streaming.json
  render:
    function: streaming
  answer: The lines under the table name the fastest mode within the tolerance of torch's probabilities and whether the
    real-time target is met.
- name: bench
  title: Data path and inference latency
  page: speed
  question: Does one data-loading worker keep up with the training step, and what does one clip cost per model under
    the paper's latency protocol?
  command:
  - python benchmarks/dataloader.py
  - python benchmarks/latency.py --device cpu --compile
  data: 'none: simulated recordings'
  results:
  - accuracy_latency-cpu.png
  - accuracy_latency.json
  - accuracy_latency.md
  - dataloader.json
  - latency-cpu.json
  - latency-cpu.md
  render:
    function: bench
  answer: The last column of the first table says whether one worker keeps up; the latency table times every model on
    each backend side by side, random weights (latency does not depend on them).
- name: optimizer_step
  title: What AdamW costs in a training step
  page: speed
  question: How much of an R3D-18 training step does AdamW take in each of torch's three forms, and do they agree?
  command:
  - python benchmarks/optimizer_step.py
  data: 'none: random N-MNIST-shaped clips'
  results:
  - optimizer_step-cpu.json
  - optimizer_step-cpu.md
  render:
    function: markdown_file
    args:
    - optimizer_step-cpu
  answer: The fused form takes the least time of the three, and the parameter differences it leaves are float rounding
    (the table); `configs/nmnist_r3d.yaml` uses it.
- name: fuzz_readers
  title: Readers under corrupted files
  page: fuzzing
  question: Does every reader, given corrupted copies of real files, either read them or raise `EventFormatError`, without
    another exception, a signal or a hang?
  command: python benchmarks/fuzz_readers.py
  data: real recordings of each format from a folder beside the checkout, generated files where they are missing
  results:
  - fuzz_readers.json
  - fuzz_readers.md
  render:
    function: markdown_file
    args:
    - fuzz_readers
  answer: 'The last column counts the other outcomes: any count there is a reader bug.'
- name: protocols
  title: The paper's protocols
  page: protocols
  question: Which of the paper's accuracy protocols have been run here, and how do the measured figures compare with
    the reported ones?
  command:
  - python benchmarks/reproduce.py dvs-gesture --root PATH
  - python benchmarks/reproduce.py nepic --root PATH
  data: DVS128 Gesture and N-EPIC Kitchens (not on this machine)
  results: []
  render:
    function: protocols
  answer: 'The figures labelled reported are the paper''s, not measured here; a protocol runs with `make reproduce-dvs-gesture
    ROOT=PATH` or `make reproduce-nepic ROOT=PATH` (a GPU job), which writes its measured figures beside them. The paper''s
    latency protocol (one clip at batch size 1) is measured on this machine: see the speed page.'
- name: at_a_glance
  title: 'What is measured here instead: the recipes against their goals'
  page: protocols
  question: Where does each recipe stand against the accuracy and fit-time goals this project set for a CPU fit, and
    what does Eq. 2 do against cross-entropy alone?
  command: python benchmarks/summarize.py
  data: the results files named in the last column
  results:
  - demo.json
  - dvs128_lec.json
  - dvs128_lec.md
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_init.json
  - dvs128_loro_init.md
  - dvs128_loro_r3d.json
  - dvs128_loro_r3d.md
  - dvs128_loro_r3d_cap.json
  - dvs128_loro_r3d_cap.md
  - dvs128_loro_r3d_sim.json
  - dvs128_loro_r3d_sim.md
  - nmnist_ablation.json
  - nmnist_ablation.md
  - nmnist_baseline.json
  - nmnist_final.json
  - nmnist_final.md
  - nmnist_held_long_all.json
  - nmnist_held_long_all.md
  - nmnist_held_r3d.json
  - nmnist_held_r3d.md
  - nmnist_held_r3d_fused.json
  - nmnist_held_r3d_fused.md
  - nmnist_held_r3d_fused_s34.json
  - nmnist_held_r3d_fused_s34.md
  - synthetic_lec.json
  - synthetic_lec.md
  render:
    function: at_a_glance
  answer: A goal is met when the mean over seeds reaches it and every fit stays within its budget (the goal met column);
    the second table pairs Eq. 2 with `alpha = 0` run by run. The studies on the other pages give each row's details.
  readme:
    marker: GLANCE
    kwargs:
      only:
      - dvs128_loro
      - dvs128_loro_r3d
      - dvs128_loro_r3d_cap
      - nmnist_held_long_all
      - nmnist_held_r3d_fused+nmnist_held_r3d_fused_s34
- name: accuracy_latency
  title: Accuracy against latency, both measured
  page: accuracy-latency
  question: Trained on the same data with the same budget, which models are on the Pareto front of accuracy against latency?
  command:
  - python benchmarks/accuracy_latency.py --datasets synthetic --seeds 0 1 2 --models vtn_resnet18 r3d_18 r2plus1d_18
    s3d swin3d_t
  - python benchmarks/accuracy_latency.py --datasets synthetic --seeds 0 1 2 --models s3d --name accuracy_latency_s3d
  - python benchmarks/accuracy_latency.py --datasets synthetic --seeds 0 1 2 --models vtn_resnet18_coords --name accuracy_latency_coords
  - python benchmarks/accuracy_latency.py --datasets synthetic --seeds 0 1 2 --models vtn_vit_tiny_fn vtn_resnet18_fn
    --name accuracy_latency_fn
  - python benchmarks/accuracy_latency.py --datasets synthetic --seeds 0 1 2 --models vtn_resnet18_fn_pos --name accuracy_latency_fn_pos
  - python benchmarks/accuracy_latency.py --datasets nmnist --seeds 0 1 2 --models swin3d_t vtn_resnet18 s3d vtn_event_cnn_s
    --name accuracy_latency_nmnist_a
  - python benchmarks/accuracy_latency.py --datasets nmnist --seeds 0 1 2 --models r2plus1d_18 r3d_18 --name accuracy_latency_nmnist_b
  - python benchmarks/accuracy_latency.py --datasets nmnist --seeds 0 --models vtn_vit_tiny_fn --name accuracy_latency_nmnist_c
  - python benchmarks/accuracy_latency.py --datasets nmnist --seeds 1 --models vtn_vit_tiny_fn --name accuracy_latency_nmnist_d
  - python benchmarks/accuracy_latency.py --datasets nmnist --seeds 2 --models vtn_vit_tiny_fn --name accuracy_latency_nmnist_e
  - python benchmarks/accuracy_latency.py --datasets synthetic --seeds 0 1 2 --models vtn_vit_small_fn --name accuracy_latency_vits
  - python benchmarks/accuracy_latency.py --merge accuracy_latency accuracy_latency_s3d accuracy_latency_coords accuracy_latency_fn
    accuracy_latency_fn_pos accuracy_latency_nmnist_a accuracy_latency_nmnist_b accuracy_latency_nmnist_c accuracy_latency_nmnist_d
    accuracy_latency_nmnist_e accuracy_latency_vits --supersede --name accuracy_latency
  data: 'the synthetic gestures and N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py` lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - accuracy_latency.json
  - accuracy_latency.md
  - accuracy_latency_measured-cpu.png
  render:
    function: accuracy_latency
  answer: 'The table''s last column marks the Pareto front: on both data sets a 3D CNN is the most accurate and the VTN
    with the small event CNN encoder the fastest. From random weights the ViT VTNs are the weakest; the paper''s setting
    starts them from ImageNet weights.'
- name: nmnist_3d
  title: The 3D CNNs against the VTN recipe on N-MNIST
  page: accuracy-latency
  question: Is the panel's lead for R3D-18 on N-MNIST a better recipe than the VTN of `configs/nmnist.yaml`, on the development
    split where choices are made?
  command:
  - python benchmarks/accuracy_latency.py --datasets nmnist --nmnist-root runs/nmnist_ablation/N-MNIST-dev --models r3d_18
    --seeds 0 1 --name accuracy_latency_nmnist_dev_a
  - python benchmarks/accuracy_latency.py --datasets nmnist --nmnist-root runs/nmnist_ablation/N-MNIST-dev --models r3d_18
    --seeds 2 --name accuracy_latency_nmnist_dev_b
  - python benchmarks/accuracy_latency.py --merge accuracy_latency_nmnist_dev_a accuracy_latency_nmnist_dev_b --name
    accuracy_latency_nmnist_dev
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - accuracy_latency.json
  - accuracy_latency.md
  - accuracy_latency_nmnist_dev.json
  - accuracy_latency_nmnist_dev.md
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_final.json
  - nmnist_final.md
  render:
    function: nmnist_3d
  answer: 'Not shown: neither paired difference excludes 0, and the held-out ids prompted the check, so they are not
    a clean test of it.'
- name: order_sensitivity
  title: Does the temporal encoder read the frames' order?
  page: accuracy-latency
  question: How much do the trained VTNs' predictions change when every test clip's frames are reversed?
  command:
  - python studies/order_sensitivity.py --runs accuracy_latency accuracy_latency_coords accuracy_latency_fn accuracy_latency_fn_pos
  data: the accuracy-latency runs' checkpoints on the synthetic gestures
  results:
  - order_sensitivity.json
  - order_sensitivity.md
  render:
    function: markdown_file
    args:
    - order_sensitivity
  answer: 'Hardly, except where the temporal position table starts on the tokens'' scale (`temporal_pos_std`), which
    is less accurate: the order enters only through that table.'
- name: vit_memorise
  title: Can a ViT VTN fit one batch from random weights?
  page: accuracy-latency
  question: 'Why does the ViT-Ti VTN stay at chance from random weights: can each encoder fit one fixed batch?'
  command: python studies/vit_memorise.py
  data: 'none: the synthetic gestures are simulated on first use'
  results:
  - vit_memorise.json
  render:
    function: vit_memorise
  answer: 'The plain ViT-Ti VTN cannot go below the constant prediction''s loss while the CNN encoders fit the batch;
    at initialisation its frames'' embeddings are nearly identical (the last column), and `frame_norm: batch` lets the
    same ViT fit it.'
- name: synthetic_lec
  title: Eq. 2 on the synthetic gestures
  page: lec
  question: Does Eq. 2 (`alpha = 1`) beat cross-entropy alone on the synthetic gestures, and is it the term's pull or
    the twin view's pass through the encoder?
  command:
  - python benchmarks/ablation.py --config configs/synthetic.yaml --name synthetic_lec_a --seeds 0 1 2 --variant no_lec=--model.alpha=0
    --variant 'paper=--model.alpha=1 --model.grad_norm_every=10' --variant 'paper_small=--model.alpha=0.1 --model.grad_norm_every=10'
    --variant 'released=--model.alpha=1 --model.loss_variant=released --model.grad_norm_every=10' --variant 'others_small=--model.alpha=0.1
    --model.loss_variant=released_other_clips --model.grad_norm_every=10' -- --trainer.num_sanity_val_steps=0
  - python benchmarks/ablation.py --config configs/synthetic.yaml --name synthetic_lec_b --seeds 3 4 --variant no_lec=--model.alpha=0
    --variant 'paper=--model.alpha=1 --model.grad_norm_every=10' --variant 'paper_small=--model.alpha=0.1 --model.grad_norm_every=10'
    --variant 'released=--model.alpha=1 --model.loss_variant=released --model.grad_norm_every=10' --variant 'others_small=--model.alpha=0.1
    --model.loss_variant=released_other_clips --model.grad_norm_every=10' -- --trainer.num_sanity_val_steps=0
  - python benchmarks/ablation.py --config configs/synthetic.yaml --name synthetic_lec_c --seeds 0 1 2 3 4 --variant
    'twin_only=--model.alpha=1e-6 --model.grad_norm_every=10' -- --trainer.num_sanity_val_steps=0
  - python benchmarks/ablation.py --merge synthetic_lec_a synthetic_lec_b synthetic_lec_c --name synthetic_lec
  data: 'none: the synthetic gestures are simulated on first use'
  results:
  - synthetic_lec.json
  - synthetic_lec.md
  render:
    function: lec_study
    args:
    - synthetic_lec
  answer: At the checkpoint chosen on validation Eq. 2 beats `alpha = 0` beyond its interval, so `configs/synthetic.yaml`
    keeps it; at the final epoch the gain is within its interval, and the control `twin_only` gains about as much, so
    the effect cannot be told apart from the twin's share of the batch-norm statistics.
- name: dvs128_lec
  title: Eq. 2 on the DVS128 recordings
  page: lec
  question: Does Eq. 2 at `alpha = 1` help `configs/folder.yaml` leave-one-recording-out?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 --name dvs128_lec_s0
    --variant 'paper=--model.alpha=1 --model.grad_norm_every=10' -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 1 --name dvs128_lec_s1
    --variant 'paper=--model.alpha=1 --model.grad_norm_every=10' -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 2 --name dvs128_lec_s2
    --variant 'paper=--model.alpha=1 --model.grad_norm_every=10' -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 3 --name dvs128_lec_s3
    --variant 'paper=--model.alpha=1 --model.grad_norm_every=10' -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 4 --name dvs128_lec_s4
    --variant 'paper=--model.alpha=1 --model.grad_norm_every=10' -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --merge dvs128_lec_s0 dvs128_lec_s1 dvs128_lec_s2 dvs128_lec_s3 dvs128_lec_s4 --name
    dvs128_lec
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_lec.json
  - dvs128_lec.md
  - dvs128_loro.json
  - dvs128_loro.md
  render:
    function: dvs128_variant
    args:
    - dvs128_lec
    - paper
  answer: 'No difference shown: the interval of the paired difference contains 0 and the same held-out recordings are
    recognised and missed with and without the term. The folder config keeps `alpha = 0`.'
- name: nmnist_ablation
  title: Eq. 2 on N-MNIST, the earlier 25-epoch recipe
  page: lec
  question: Does Eq. 2 at `alpha = 1` help the earlier N-MNIST recipe (25 epochs, checkpoint chosen on validation) on
    the held-out ids?
  command:
  - python studies/nmnist_ablation.py --seeds 0 1 2 3 4 --variants recipe lec_paper
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_ablation.json
  - nmnist_ablation.md
  render:
    function: ablation
    args:
    - nmnist_ablation
  answer: 'No: it costs accuracy beyond its interval (the verdict line), and its gradient at the encoder is many times
    the cross-entropy''s (the gradient-norm table).'
- name: nmnist_lec_dev
  title: Eq. 2's weight on N-MNIST
  page: lec
  question: Is there a smaller weight of Eq. 2 that helps on N-MNIST's development split?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_dev --seeds 0 1 2 --variants recipe lec_a0.03 lec_paper_small
    lec_a0.3
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_lec_dev.json
  - nmnist_lec_dev.md
  render:
    function: ablation
    args:
    - nmnist_lec_dev
  answer: No weight measured beats `alpha = 0` (the verdict lines); the five-seed study below has every form of the term.
- name: nmnist_lec5
  title: Every form of the term, five seeds
  page: lec
  question: Does any form of the event-contrastive term (weight, temperature, warm-up, twin view, negatives) beat `alpha
    = 0` over five paired seeds?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_dev --seeds 0 1 2 --variants recipe lec_a0.03 lec_paper_small
    lec_a0.3
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_dev_s34 --seeds 3 4 --variants recipe lec_a0.03 -- --trainer.max_epochs=25
    --checkpoint.monitor=val/macro_acc
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_more_a --seeds 0 1 2 3 4 --variants lec_batch_small lec_warmup
    -- --trainer.max_epochs=25 --checkpoint.monitor=val/macro_acc
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_more_b --seeds 0 1 2 3 4 --variants lec_weak_twin lec_tau0.5
    -- --trainer.max_epochs=25 --checkpoint.monitor=val/macro_acc
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_more_c --seeds 0 1 2 --variants lec_others_small -- --trainer.max_epochs=25
    --checkpoint.monitor=val/macro_acc
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_more_d --seeds 3 4 --variants lec_others_small -- --trainer.max_epochs=25
    --checkpoint.monitor=val/macro_acc
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_more_e --seeds 0 1 2 --variants lec_twin_only -- --trainer.max_epochs=25
    --checkpoint.monitor=val/macro_acc
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_more_f --seeds 3 --variants lec_twin_only -- --trainer.max_epochs=25
    --checkpoint.monitor=val/macro_acc
  - python studies/nmnist_ablation.py --dev --name nmnist_lec_more_g --seeds 4 --variants lec_twin_only -- --trainer.max_epochs=25
    --checkpoint.monitor=val/macro_acc
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_lec_dev.json
  - nmnist_lec_dev.md
  - nmnist_lec_dev_s34.json
  - nmnist_lec_dev_s34.md
  - nmnist_lec_more_a.json
  - nmnist_lec_more_a.md
  - nmnist_lec_more_b.json
  - nmnist_lec_more_b.md
  - nmnist_lec_more_c.json
  - nmnist_lec_more_c.md
  - nmnist_lec_more_d.json
  - nmnist_lec_more_d.md
  - nmnist_lec_more_e.json
  - nmnist_lec_more_e.md
  - nmnist_lec_more_f.json
  - nmnist_lec_more_f.md
  - nmnist_lec_more_g.json
  - nmnist_lec_more_g.md
  render:
    function: nmnist_lec5
  answer: 'The block''s last line answers it. Forms that keep the other frames of the anchor''s own clip among the negatives
    cost accuracy even where their gradient is smaller than the cross-entropy''s; with negatives from the batch the term
    costs nothing measurable and adds nothing. The recipes train with cross-entropy only; `loss_variant: paper` stays
    the reproduction of the paper, whose reported gain on DVS Gesture is not reproduced by any form measured here (from
    random weights, on N-MNIST).'
- name: dvs128_loro
  title: '`configs/folder.yaml`, leave-one-recording-out'
  page: dvs128
  question: How well does `configs/folder.yaml` recognise a DVS128 recording it never saw (each fold trains on seven
    recordings and tests the eighth)?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 --name dvs128_loro
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 1 --name dvs128_loro_s1
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 2 --name dvs128_loro_s2
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 3 --name dvs128_loro_s3
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 4 --name dvs128_loro_s4
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --merge dvs128_loro dvs128_loro_s1 dvs128_loro_s2 dvs128_loro_s3 dvs128_loro_s4 --name
    dvs128_loro
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  render:
    function: ablation
    args:
    - dvs128_loro
  answer: 'Below the goal for held-out recordings: the failing folds are those holding out one of the two walking recordings,
    whose model has seen walking in a single recording. With two recordings of a class, more recordings are the remedy,
    not a tuned recipe.'
- name: dvs128_loro_density
  title: Event rate taken away (`data.view_aug`)
  page: dvs128
  question: Does scaling the training view's window and dropping events, so that a class cannot be told by its event
    rate, mend the walking folds?
  command:
  - 'python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 --name dvs128_loro_density
    --variant ''density=--data.init_args.view_aug=''"''"''{rho_prob: 1.0, rho_scale: [0.33, 3.0], drop_prob: 0.5, drop_fraction:
    [0.0, 0.6]}''"''"'''' -- --data.init_args.root=$DVS128_ROOT'
  - 'python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 1 --name dvs128_loro_density_s1
    --variant ''density=--data.init_args.view_aug=''"''"''{rho_prob: 1.0, rho_scale: [0.33, 3.0], drop_prob: 0.5, drop_fraction:
    [0.0, 0.6]}''"''"'''' -- --data.init_args.root=$DVS128_ROOT'
  - python benchmarks/ablation.py --merge dvs128_loro_density dvs128_loro_density_s1 --name dvs128_loro_density
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_density.json
  - dvs128_loro_density.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_density
    - density
  answer: No gain beyond its interval; the dense walking recording is still missed. `configs/folder.yaml` stays as it
    is; `data.view_aug` is an option.
- name: dvs128_loro_binary
  title: Binary frames
  page: dvs128
  question: 'Does a binary frame (`frames.normalize: binary`) instead of `log1p` counts mend the walking folds?'
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 --name dvs128_loro_binary
    --variant binary=--data.init_args.frames.normalize=binary -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 1 --name dvs128_loro_binary_s1
    --variant binary=--data.init_args.frames.normalize=binary -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --merge dvs128_loro_binary dvs128_loro_binary_s1 --name dvs128_loro_binary
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_binary.json
  - dvs128_loro_binary.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_binary
    - binary
  answer: 'No difference shown: both walking recordings are still missed, so event counts are not what the model learns
    walking from. The config keeps `log1p`.'
- name: dvs128_loro_fn
  title: The frame norm
  page: dvs128
  question: 'Does standardising the frame embeddings before the temporal encoder (`frame_norm: batch`) help?'
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 --name dvs128_loro_fn
    --variant frame_norm=--model.model.init_args.frame_norm=batch -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 1 --name dvs128_loro_fn_s1
    --variant frame_norm=--model.model.init_args.frame_norm=batch -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --merge dvs128_loro_fn dvs128_loro_fn_s1 --name dvs128_loro_fn
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_fn.json
  - dvs128_loro_fn.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_fn
    - frame_norm
  answer: No difference shown; both walking recordings are still missed. The config stays without it.
- name: dvs128_loro_pool4
  title: Features pooled to a grid
  page: dvs128
  question: 'Does keeping where in the frame the motion is (`pool4`: the encoder''s features pooled to a 4x4 grid) help?'
  command:
  - 'python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 --name dvs128_loro_pool4
    --variant ''pool4=--model.model.init_args.backbone_kwargs=''"''"''{pool: 4}''"''"'' --model.model.init_args.temporal_dim=128
    --model.model.init_args.proj_dim=null'' -- --data.init_args.root=$DVS128_ROOT'
  - 'python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 1 --name dvs128_loro_pool4_s1
    --variant ''pool4=--model.model.init_args.backbone_kwargs=''"''"''{pool: 4}''"''"'' --model.model.init_args.temporal_dim=128
    --model.model.init_args.proj_dim=null'' -- --data.init_args.root=$DVS128_ROOT'
  - python benchmarks/ablation.py --merge dvs128_loro_pool4 dvs128_loro_pool4_s1 --name dvs128_loro_pool4
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_pool4.json
  - dvs128_loro_pool4.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_pool4
    - pool4
  answer: 'No difference shown: where the motion lies is not what the walking folds lack. The config keeps one average.'
- name: dvs128_loro_tbins
  title: Time bins within a frame
  page: dvs128
  question: 'Does showing which way an edge moves within a frame (`frames.time_bins: 4`) help?'
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 1 --name dvs128_loro_tbins
    --variant tbins4=--data.init_args.frames.time_bins=4 --jobs 2 -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_tbins.json
  - dvs128_loro_tbins.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_tbins
    - tbins4
  answer: 'No gain: lower on average, both walking recordings still missed, and the sparse clamp recording loses most.
    The config keeps one bin per frame.'
- name: dvs128_walking
  title: The two walking folds alone
  page: dvs128
  question: Which changes mend the two failing folds (`--only-folds 6 7`), and does a 3D CNN?
  command:
  - 'python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 6 7 --checkpoint last --seeds
    0 --name dvs128_walking_s0 --variant config= --variant denoise=--data.init_args.denoise_us=10000 --variant ''noise=--data.init_args.view_aug=''"''"''{rho_prob:
    0.0, drop_prob: 0.0, noise_prob: 0.8, noise_hz: [0.0, 1.0]}''"''"'''' --variant ''zoom_out=--data.init_args.spatial.scale=[0.5,4.0]''
    --variant ''denoise_density=--data.init_args.denoise_us=10000 --data.init_args.view_aug=''"''"''{rho_prob: 1.0, rho_scale:
    [0.33, 3.0], drop_prob: 1.0, drop_fraction: [0.0, 0.85]}''"''"'''' --variant ''r3d_32=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32'' -- --data.init_args.root=$DVS128_ROOT'
  - 'python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 6 7 --checkpoint last --seeds
    1 --name dvs128_walking_s1 --variant config= --variant denoise=--data.init_args.denoise_us=10000 --variant ''noise=--data.init_args.view_aug=''"''"''{rho_prob:
    0.0, drop_prob: 0.0, noise_prob: 0.8, noise_hz: [0.0, 1.0]}''"''"'''' --variant ''zoom_out=--data.init_args.spatial.scale=[0.5,4.0]''
    --variant ''denoise_density=--data.init_args.denoise_us=10000 --data.init_args.view_aug=''"''"''{rho_prob: 1.0, rho_scale:
    [0.33, 3.0], drop_prob: 1.0, drop_fraction: [0.0, 0.85]}''"''"'''' --variant ''r3d_32=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32'' -- --data.init_args.root=$DVS128_ROOT'
  - python benchmarks/ablation.py --merge dvs128_walking_s0 dvs128_walking_s1 --name dvs128_walking
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_walking.json
  - dvs128_walking.md
  render:
    function: ablation
    args:
    - dvs128_walking
    kwargs:
      runs: true
  answer: Only the 3D CNN recognised windows of the dense walking recording, on one seed. These are screens of two folds,
    not leave-one-recording-out figures.
- name: dvs128_probe_f7
  title: What the fold-7 model reads
  page: dvs128
  question: What does the model that misses the dense walking recording rely on, judged from its predictions on edited
    copies of the recordings?
  command: python studies/recording_probe.py --ckpt runs/ablation/dvs128_walking_s0/config_s0_f7/version_0/checkpoints/last.ckpt
    --name dvs128_probe_f7
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy),
    and the checkpoint the results file names'
  results:
  - dvs128_probe_f7.json
  - dvs128_probe_f7.md
  render:
    function: markdown_file
    args:
    - dvs128_probe_f7
  answer: 'Not where things are (flipping changes no window''s class); removing the isolated noise events or most events
    turns the sparse clamp recording into walking: it learnt walking as a clean, sparse recording.'
- name: dvs128_loro_r3d
  title: R3D-18 in place of the VTN
  page: dvs128
  question: Over all folds, does R3D-18 at 32x32 (`configs/folder_r3d.yaml`) beat the VTN of `configs/folder.yaml`?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 --name dvs128_loro_r3d
    --variant 'r3d_32=--config=configs/accuracy_latency/models/r3d_18.yaml --data.init_args.frames.img_size=32' -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 1 --name dvs128_loro_r3d_s1
    --variant 'r3d_32=--config=configs/accuracy_latency/models/r3d_18.yaml --data.init_args.frames.img_size=32' -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 2 --jobs 2 --name
    dvs128_loro_r3d_s2 --variant 'r3d_32=--config=configs/accuracy_latency/models/r3d_18.yaml --data.init_args.frames.img_size=32'
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 3 4 --jobs 2 --name
    dvs128_loro_r3d_s34 --variant 'r3d_32=--config=configs/accuracy_latency/models/r3d_18.yaml --data.init_args.frames.img_size=32'
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --merge dvs128_loro_r3d dvs128_loro_r3d_s1 dvs128_loro_r3d_s2 dvs128_loro_r3d_s34 --name
    dvs128_loro_r3d
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_r3d.json
  - dvs128_loro_r3d.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_r3d
    - r3d_32
  answer: 'Not shown: the interval over the paired folds contains 0 (the per-seed line gives each seed), and it was tried
    because of these folds. `configs/folder.yaml` stays the VTN; the 3D CNN is a config of its own. Neither reaches the
    goal.'
- name: dvs128_loro_tsm
  title: The temporal shift in the VTN's encoder
  page: dvs128
  question: Does mixing neighbouring frames inside the encoder (`temporal_shift`), the VTN's free step toward a 3D CNN,
    help?
  command:
  - 'python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 1 --jobs 2 --name
    dvs128_loro_tsm --variant ''tsm=--model.model.init_args.backbone_kwargs=''"''"''{temporal_shift: 0.25}''"''"''''
    -- --data.init_args.root=$DVS128_ROOT'
  - 'python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 2 --jobs 2 --name
    dvs128_loro_tsm_s2 --variant ''tsm=--model.model.init_args.backbone_kwargs=''"''"''{temporal_shift: 0.25}''"''"''''
    -- --data.init_args.root=$DVS128_ROOT'
  - python benchmarks/ablation.py --merge dvs128_loro_tsm dvs128_loro_tsm_s2 --name dvs128_loro_tsm
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_tsm.json
  - dvs128_loro_tsm.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_tsm
    - tsm
  answer: No gain, and both walking recordings are missed on every seed; with three seeds it was not carried further.
    The config is unchanged.
- name: dvs128_loro_init
  title: Pretrained on the synthetic gestures
  page: dvs128
  question: Does starting every fold's fit from a VTN trained on the synthetic gestures (`--model.init_from`) help?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 1 2 3 4 --jobs 2
    --name dvs128_loro_init --variant synthetic_init=--model.init_from=runs/pretrain_synthetic/version_1/checkpoints/last.ckpt
    -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy);
    the pretraining command is in the results file''s note'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_loro_init.json
  - dvs128_loro_init.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_init
    - synthetic_init
  answer: 'No gain shown: the paired difference is within its interval and the walking folds fail as before. The config
    keeps its random start; `init_from` is there for a larger related data set.'
- name: dvs128_walking_r3d_init
  title: R3D-18 pretrained on the synthetic gestures
  page: dvs128
  question: Does the same start help R3D-18 on the two walking folds?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 6 7 --checkpoint last --seeds 0
    1 --jobs 2 --name dvs128_walking_r3d_init --variant 'r3d_32_init=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32 --model.init_from=runs/pretrain_synthetic_r3d/version_0/checkpoints/last.ckpt'
    -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro_r3d.json
  - dvs128_loro_r3d.md
  - dvs128_walking_r3d_init.json
  - dvs128_walking_r3d_init.md
  render:
    function: dvs128_variant
    args:
    - dvs128_walking_r3d_init
    - r3d_32_init
    kwargs:
      against: dvs128_loro_r3d
      base_label: r3d_32
  answer: Level or worse on every run, so it was not carried to all folds. `configs/folder_r3d.yaml` is unchanged.
- name: dvs128_walking_sim
  title: Simulated walkers for the VTN
  page: dvs128
  question: Do walking recordings simulated from a video (`extra_train_root`), in two framings, mend the walking folds
    for the VTN?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 6 7 --checkpoint last --seeds 0
    1 --jobs 2 --name dvs128_walking_sim --variant sim_walking=--data.init_args.extra_train_root=runs/sim/vtest_walking
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 6 7 --checkpoint last --seeds 0
    1 --jobs 2 --name dvs128_walking_sim_close --variant sim_walking_close=--data.init_args.extra_train_root=runs/sim/vtest_walking_close
    -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy);
    the simulated recordings'' commands are in the results files'' notes'
  results:
  - dvs128_loro.json
  - dvs128_loro.md
  - dvs128_walking_sim.json
  - dvs128_walking_sim.md
  - dvs128_walking_sim_close.json
  - dvs128_walking_sim_close.md
  render:
  - function: dvs128_variant
    args:
    - dvs128_walking_sim
    - sim_walking
  - function: dvs128_variant
    args:
    - dvs128_walking_sim_close
    - sim_walking_close
  answer: 'No, in neither framing: its fold-7 model still calls the dense walking recording clamp.'
- name: dvs128_walking_r3d_sim
  title: Simulated walkers for R3D-18
  page: dvs128
  question: Do the same simulated walkers help R3D-18 on the walking folds?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 6 7 --checkpoint last --seeds 0
    1 --jobs 2 --name dvs128_walking_r3d_sim --variant 'r3d_32_sim=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32 --data.init_args.extra_train_root=runs/sim/vtest_walking' -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy);
    the simulated recordings'' commands are in the results file''s note'
  results:
  - dvs128_loro_r3d.json
  - dvs128_loro_r3d.md
  - dvs128_walking_r3d_sim.json
  - dvs128_walking_r3d_sim.md
  render:
    function: dvs128_variant
    args:
    - dvs128_walking_r3d_sim
    - r3d_32_sim
    kwargs:
      against: dvs128_loro_r3d
      base_label: r3d_32
  answer: The dense walking recording is recognised with them and not without (the recording columns), in a screen whose
    interval still spans 0; it was carried to all folds (next study).
- name: dvs128_loro_r3d_sim
  title: Simulated walkers for R3D-18, all folds
  page: dvs128
  question: Does the gain of the simulated walkers hold over all folds, and what does it cost the other classes?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --checkpoint last --seeds 0 1 2 --jobs 2 --name
    dvs128_loro_r3d_sim --variant 'r3d_32_sim=--config=configs/accuracy_latency/models/r3d_18.yaml --data.init_args.frames.img_size=32
    --data.init_args.extra_train_root=runs/sim/vtest_walking' -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro_r3d.json
  - dvs128_loro_r3d.md
  - dvs128_loro_r3d_sim.json
  - dvs128_loro_r3d_sim.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_r3d_sim
    - r3d_32_sim
    kwargs:
      against: dvs128_loro_r3d
      base_label: r3d_32
  answer: It holds on the walking folds and costs the dense clamp recording, which loses windows to walking (the fold
    rows). The goal is not met; `configs/folder_r3d.yaml` is unchanged.
- name: dvs128_r3d_simrate_screen
  title: Walkers at the recordings' median rate
  page: dvs128
  question: Is it the walkers' density? Walkers simulated at the real recordings' median event rate (`--target-rate-hz`),
    on the three folds that moved.
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 1 6 7 --checkpoint last --seeds
    0 1 2 --jobs 2 --name dvs128_r3d_simrate_screen --variant 'r3d_32_simrate=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32 --data.init_args.extra_train_root=runs/sim/vtest_walking_rate' -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro_r3d_sim.json
  - dvs128_loro_r3d_sim.md
  - dvs128_r3d_simrate_screen.json
  - dvs128_r3d_simrate_screen.md
  render:
    function: dvs128_variant
    args:
    - dvs128_r3d_simrate_screen
    - r3d_32_simrate
    kwargs:
      against: dvs128_loro_r3d_sim
      base_label: r3d_32_sim
  answer: 'The confusion changes sides with the density (the fold rows): the model tells walking from clamp by how many
    events a frame holds more than by how they move.'
- name: dvs128_r3d_cap_screen
  title: Frames capped in events (screen)
  page: dvs128
  question: Does counting at most a fixed number of events per frame (`frames.max_events`), so that density is no cue,
    help on the same folds?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 1 6 7 --checkpoint last --seeds
    0 1 2 --jobs 2 --name dvs128_r3d_cap_screen --variant 'r3d_32_simrate_cap300=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32 --data.init_args.extra_train_root=runs/sim/vtest_walking_rate --data.init_args.frames.max_events=300'
    -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_r3d_cap_screen.json
  - dvs128_r3d_cap_screen.md
  - dvs128_r3d_simrate_screen.json
  - dvs128_r3d_simrate_screen.md
  render:
    function: dvs128_variant
    args:
    - dvs128_r3d_cap_screen
    - r3d_32_simrate_cap300
    kwargs:
      against: dvs128_r3d_simrate_screen
      base_label: r3d_32_simrate
  answer: Against the rate-matched walkers alone it gains on both walking folds and keeps the dense clamp recording;
    it was carried to the other folds (next study).
- name: dvs128_loro_r3d_cap
  title: Frames capped in events, all folds
  page: dvs128
  question: What does the cap give over all folds, against the denser walkers?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 1 6 7 --checkpoint last --seeds
    0 1 2 --jobs 2 --name dvs128_r3d_cap_screen --variant 'r3d_32_simrate_cap300=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32 --data.init_args.extra_train_root=runs/sim/vtest_walking_rate --data.init_args.frames.max_events=300'
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 0 2 3 4 5 --checkpoint last --seeds
    0 1 2 --jobs 2 --name dvs128_r3d_cap_rest --variant 'r3d_32_simrate_cap300=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32 --data.init_args.extra_train_root=runs/sim/vtest_walking_rate --data.init_args.frames.max_events=300'
    -- --data.init_args.root=$DVS128_ROOT
  - python benchmarks/ablation.py --merge dvs128_r3d_cap_screen dvs128_r3d_cap_rest --name dvs128_loro_r3d_cap
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_loro_r3d_cap.json
  - dvs128_loro_r3d_cap.md
  - dvs128_loro_r3d_sim.json
  - dvs128_loro_r3d_sim.md
  render:
    function: dvs128_variant
    args:
    - dvs128_loro_r3d_cap
    - r3d_32_simrate_cap300
    kwargs:
      against: dvs128_loro_r3d_sim
      base_label: r3d_32_sim
  answer: 'The paired difference spans 0 and the goal is not met; the cap costs little where the earlier models were
    right and the dense walking recording is now the one that fails most (the fold rows). `configs/folder_r3d.yaml` is
    unchanged. For few recordings of a class: simulate more at the recordings'' median rate, add them with `extra_train_root`,
    and cap the frames.'
- name: dvs128_r3d_denoise_screen
  title: The background-activity filter on top (screen)
  page: dvs128
  question: Does removing the haze of background events (`data.denoise_us`) mend the dense walking recording under the
    cap?
  command:
  - python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --only-folds 1 6 7 --checkpoint last --seeds
    0 1 2 --jobs 2 --name dvs128_r3d_denoise_screen --variant 'r3d_32_simrate_cap300_denoise=--config=configs/accuracy_latency/models/r3d_18.yaml
    --data.init_args.frames.img_size=32 --data.init_args.extra_train_root=runs/sim/vtest_walking_rate --data.init_args.frames.max_events=300
    --data.init_args.denoise_us=10000' -- --data.init_args.root=$DVS128_ROOT
  data: '`DVS128_ROOT`: the 8 DVS128 recordings of three classes of walking, standing_up and clamp (not shipped: point `DVS128_ROOT` at your copy)'
  results:
  - dvs128_r3d_cap_screen.json
  - dvs128_r3d_cap_screen.md
  - dvs128_r3d_denoise_screen.json
  - dvs128_r3d_denoise_screen.md
  render:
    function: dvs128_variant
    args:
    - dvs128_r3d_denoise_screen
    - r3d_32_simrate_cap300_denoise
    kwargs:
      against: dvs128_r3d_cap_screen
      base_label: r3d_32_simrate_cap300
  answer: 'No: the dense walking recording is still called clamp and the sparse one loses a seed; the paired difference
    is below 0 on average within an interval that spans it. Not carried further.'
- name: nmnist_final
  title: The 50-epoch VTN recipe on the held-out ids
  page: nmnist
  question: How does the VTN recipe of `configs/nmnist.yaml` until 11d8ead (50 epochs, a validation tenth) score on ids
    801-1000, and against the earlier 25-epoch recipe?
  command:
  - python studies/nmnist_ablation.py --name nmnist_final --variants epochs50 --checkpoint last --seeds 0 1 2 3 4
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_ablation.json
  - nmnist_ablation.md
  - nmnist_final.json
  - nmnist_final.md
  render:
    function: nmnist_final
  answer: The table and the paired line give it; it stays below the accuracy goal set for these ids (the overview on
    the protocols page).
- name: nmnist_held_long_all
  title: '`configs/nmnist.yaml` on the held-out ids'
  page: nmnist
  question: 'Is the development split''s gain of the present config (`long_all`: 100 epochs on every Train recording)
    confirmed on ids 801-1000?'
  command:
  - python studies/nmnist_ablation.py --name nmnist_held_long_all --variants long_all --checkpoint last --seeds 0 1 2
    3 4 --jobs 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_final.json
  - nmnist_final.md
  - nmnist_held_long_all.json
  - nmnist_held_long_all.md
  render:
    function: nmnist_held_variant
    args:
    - nmnist_held_long_all
  answer: 'Not confirmed: the interval of the paired difference contains 0 and the mean stays below the goal. The choice
    stands as made on the development split; the R3D-18 recipe further down meets the accuracy goal.'
- name: nmnist_held_long_all_alone
  title: '`configs/nmnist.yaml` fitted alone'
  page: nmnist
  question: How long does the config's fit take with the CPU to itself?
  command:
  - python studies/nmnist_ablation.py --name nmnist_held_long_all_alone --variants long_all --checkpoint last --seeds
    0 --jobs 1
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_held_long_all.json
  - nmnist_held_long_all.md
  - nmnist_held_long_all_alone.json
  - nmnist_held_long_all_alone.md
  render:
    function: fit_alone
    args:
    - nmnist_held_long_all_alone
    - long_all
    - nmnist_held_long_all
    - long_all
  answer: The verdict beside the fit time says whether it is within the budget; runs of one seed are not bit-identical
    across thread counts.
- name: nmnist_final_m
  title: The wider encoder on the held-out ids
  page: nmnist
  question: Does the development split's preference for the wider `event_cnn_m` carry to ids 801-1000?
  command:
  - python studies/nmnist_ablation.py --name nmnist_final_m --variants cnn_m --checkpoint last --seeds 0 1 2 3 4 -- --trainer.max_epochs=25
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_final.json
  - nmnist_final.md
  - nmnist_final_m.json
  - nmnist_final_m.md
  render:
    function: nmnist_held_variant
    args:
    - nmnist_final_m
  answer: The paired line answers it; `configs/nmnist.yaml` keeps `event_cnn_s`, which costs a fraction of the parameters
    and fit time.
- name: nmnist_final_tta
  title: The recipe rerun, with test-time shifts
  page: nmnist
  question: Does a rerun repeat each seed's accuracy, and do test-time shifts (`tta9`, `tta5`) help?
  command:
  - python studies/nmnist_ablation.py --name nmnist_final_tta --variants recipe --checkpoint last --seeds 0 1 2 3 4 --jobs
    2 --test-variant 'tta9=--model.test_shifts=[[0,0],[1,0],[-1,0],[0,1],[0,-1],[1,1],[1,-1],[-1,1],[-1,-1]]' --test-variant
    'tta5=--model.test_shifts=[[0,0],[2,0],[-2,0],[0,2],[0,-2]]'
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_final.json
  - nmnist_final.md
  - nmnist_final_tta.json
  - nmnist_final_tta.md
  render:
    function: nmnist_rerun
    args:
    - nmnist_final_tta
  answer: The last line counts the seeds that repeated; the shifted views move the mean within their intervals, so `configs/nmnist.yaml`
    tests each clip once.
- name: nmnist_curve
  title: The learning curve
  page: nmnist
  question: 'Is the recipe short of data: what does it reach on fewer training ids?'
  command:
  - python studies/nmnist_ablation.py --name nmnist_final --variants epochs50 --checkpoint last --seeds 0 1 2 3 4
  - python studies/nmnist_ablation.py --name nmnist_curve_a --train-ids 200 400 --checkpoint last --seeds 0 1
  - python studies/nmnist_ablation.py --name nmnist_curve_b --train-ids 200 400 --checkpoint last --seeds 2
  - python benchmarks/ablation.py --merge nmnist_final nmnist_curve_a nmnist_curve_b --name nmnist_curve
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000; `--train-ids` makes the smaller training sets'
  results:
  - nmnist_curve.json
  - nmnist_curve.md
  render:
    function: nmnist_curve
  answer: 'The held-out error falls with every doubling of the training ids, by less each time (the last line): the goal
    on these ids takes more training recordings than this machine has, not a recipe change measured so far.'
- name: nmnist_dev
  title: 'How the recipe was chosen: one change at a time'
  page: nmnist
  question: Against the earlier 25-epoch recipe on the development split, which single change helps, tested at the best-on-validation
    and the final checkpoint?
  command:
  - python studies/nmnist_ablation.py --dev --seeds 0 1 2 --variants recipe affine ema combo epochs50 cnn_m
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  render:
    function: ablation
    args:
    - nmnist_dev
  answer: The checkpoint chosen on validation is often a lucky spike, so the config keeps the final epoch; tested there,
    50 epochs and the wider encoder scored best, zoom/rotation and an EMA of the weights did not help.
- name: nmnist_dev_coords
  title: Coordinate channels
  page: nmnist
  question: Do each pixel's x and y as input channels (`coord_channels`) help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_coords --variants coords --checkpoint last --seeds 0 1
    2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_coords.json
  - nmnist_dev_coords.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_coords
    - coords
  answer: No gain shown (the paired line); the config stays without them.
- name: nmnist_dev_fn
  title: The frame norm
  page: nmnist
  question: 'Does the frame norm (`frame_norm: batch`) help on N-MNIST?'
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_fn --variants frame_norm --checkpoint last --seeds 0 1
    2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_fn.json
  - nmnist_dev_fn.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_fn
    - frame_norm
  answer: No gain (the interval contains 0); the config stays without it.
- name: nmnist_dev_all
  title: Every Train recording trained on
  page: nmnist
  question: Does training on the validation tenth too (`all_train`) help at 50 epochs?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_all --variants all_train --checkpoint last --seeds 0 1
    2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_all.json
  - nmnist_dev_all.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_all
    - all_train
  answer: Nothing measurable alone (the paired line); it was measured again with the longer schedule (`long_all`, below).
- name: nmnist_dev_cutmix
  title: CutMix on events
  page: nmnist
  question: Does CutMix on events (`data.mix`) help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_cutmix --variants cutmix --checkpoint last --seeds 0 1
    2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_cutmix.json
  - nmnist_dev_cutmix.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_cutmix
    - cutmix
  answer: 'No: lower (the paired line); the recipe stays without it.'
- name: nmnist_dev_epochs100
  title: Twice the schedule
  page: nmnist
  question: Do 100 epochs instead of 50 help alone?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_epochs100 --variants epochs100 --checkpoint last --seeds
    0 1 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_epochs100.json
  - nmnist_dev_epochs100.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_epochs100
    - epochs100
  answer: Not measurably (the paired line); combined with every Train recording it does (`long_all`, below).
- name: nmnist_dev_frames8
  title: Twice the frames at half the window
  page: nmnist
  question: Do 8 frames of half the window help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_frames8 --variants frames8 --checkpoint last --seeds 0
    1 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_frames8.json
  - nmnist_dev_frames8.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_frames8
    - frames8
  answer: 'No: below the recipe at twice the fit time, so it was stopped early.'
- name: nmnist_dev_eventdrop
  title: EventDrop on the training view
  page: nmnist
  question: Does EventDrop (dropping events at random, by time or by box) help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_eventdrop --variants eventdrop --checkpoint last --seeds
    0 1 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_eventdrop.json
  - nmnist_dev_eventdrop.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_eventdrop
    - eventdrop
  answer: 'No: below the recipe (the paired line); at this size the events are what tells the digits apart.'
- name: nmnist_dev_pool4
  title: Features pooled to a grid
  page: nmnist
  question: Does pooling the encoder's features to a 4x4 grid help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_pool4 --variants pool4 --checkpoint last --seeds 0 1 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_pool4.json
  - nmnist_dev_pool4.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_pool4
    - pool4
  answer: 'No: one seed fell far below and the larger head trains less stably; the config keeps one average.'
- name: nmnist_dev_tta
  title: The recipe rerun with test-time shifts (development split)
  page: nmnist
  question: Do test-time shifts help on the development split, and does a rerun of the recipe repeat?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_tta --variants recipe --checkpoint last --seeds 0 1 2 --jobs
    2 --test-variant 'tta9=--model.test_shifts=[[0,0],[1,0],[-1,0],[0,1],[0,-1],[1,1],[1,-1],[-1,1],[-1,-1]]' --test-variant
    'tta5=--model.test_shifts=[[0,0],[2,0],[-2,0],[0,2],[0,-2]]'
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: ablation
    args:
    - nmnist_dev_tta
  answer: The shifted views change next to nothing; the changes below are paired with these runs, made with the same
    code at the same time.
- name: nmnist_dev_rho
  title: The paper's random window, and smaller batches
  page: nmnist
  question: Do the paper's random aggregation window on the training view (`rho_aug`) or batches of 16 (`bs16`) help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_rho --variants rho_aug bs16 --checkpoint last --seeds 0
    1 2 --jobs 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_rho.json
  - nmnist_dev_rho.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_rho
    - rho_aug
    - bs16
    kwargs:
      base: nmnist_dev_tta
  answer: Neither helps (the lines against the recipe).
- name: nmnist_dev_tbins
  title: Time bins within a frame
  page: nmnist
  question: 'Does cutting each frame into time bins (`frames.time_bins: 4`) help?'
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_tbins --variants tbins4 --checkpoint last --seeds 0 1 2
    --jobs 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_tbins.json
  - nmnist_dev_tbins.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_tbins
    - tbins4
    kwargs:
      base: nmnist_dev_tta
  answer: 'No: worse beyond its interval and slower to fit; the config keeps one bin per frame.'
- name: nmnist_dev_resnet
  title: A residual frame encoder
  page: nmnist
  question: Does a deeper, residual encoder (`event_resnet_s`, fitted under bf16 autocast) help, and what does bf16 alone
    cost?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_resnet --variants bf16 resnet_bf16 --checkpoint last --seeds
    0 1 2 --jobs 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_resnet.json
  - nmnist_dev_resnet.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_resnet
    - bf16
    - resnet_bf16
    kwargs:
      base: nmnist_dev_tta
  answer: See the five-seed comparison below.
- name: nmnist_dev_resnet_s34
  title: The residual encoder, five seeds
  page: nmnist
  question: Over five paired seeds, is the residual encoder better than the recipe?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_resnet_s34 --variants recipe resnet_bf16 --checkpoint last
    --seeds 3 4 --jobs 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_resnet.json
  - nmnist_dev_resnet.md
  - nmnist_dev_resnet_s34.json
  - nmnist_dev_resnet_s34.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_more_seeds
    args:
    - nmnist_dev_resnet_s34
    - resnet_bf16
    kwargs:
      first: nmnist_dev_resnet
  answer: 'No gain: level within about a point either way, at a longer fit. `event_resnet_s` stays an option.'
- name: nmnist_dev_tsm
  title: The temporal shift
  page: nmnist
  question: Does mixing neighbouring frames inside the encoder (`temporal_shift`) help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_tsm --variants tsm --checkpoint last --seeds 0 1 2 --jobs
    2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_tsm.json
  - nmnist_dev_tsm.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_tsm
    - tsm
    kwargs:
      base: nmnist_dev_tta
  answer: See the five-seed comparison below.
- name: nmnist_dev_tsm_s34
  title: The temporal shift, five seeds
  page: nmnist
  question: Over five paired seeds, does the temporal shift help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_tsm_s34 --variants tsm --checkpoint last --seeds 3 4 --jobs
    1
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_resnet_s34.json
  - nmnist_dev_resnet_s34.md
  - nmnist_dev_tsm.json
  - nmnist_dev_tsm.md
  - nmnist_dev_tsm_s34.json
  - nmnist_dev_tsm_s34.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_more_seeds
    args:
    - nmnist_dev_tsm_s34
    - tsm
    kwargs:
      first: nmnist_dev_tsm
      recipe_also: &id001
      - nmnist_dev_resnet_s34
  answer: 'No gain: level with the recipe. `temporal_shift` stays an option.'
- name: nmnist_dev_img48
  title: A larger input
  page: nmnist
  question: Does resizing the frames to 48x48 help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_img48 --variants img48 --checkpoint last --seeds 0 1 2
    --jobs 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_img48.json
  - nmnist_dev_img48.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_img48
    - img48
    kwargs:
      base: nmnist_dev_tta
  answer: 'No: worse on every seed at a longer fit; resizing adds no information. The config keeps the sensor''s size.'
- name: nmnist_dev_distill
  title: Distillation from R3D-18
  page: nmnist
  question: Can an R3D-18 teacher (`model.distill_from`) teach the VTN, with or without function matching on mixed clips?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_distill --variants distill --checkpoint last --seeds 0
    1 2 --jobs 2 --teacher runs/nmnist_ablation/nmnist_dev_r3d_fused/nmnist_r3d_s3/version_0/checkpoints/last.ckpt
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_distill_mix --variants distill_mix --checkpoint last --seeds
    0 1 2 --jobs 2 --teacher runs/nmnist_ablation/nmnist_dev_r3d_fused/nmnist_r3d_s3/version_0/checkpoints/last.ckpt
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`); the teacher checkpoint the results
    files name'
  results:
  - nmnist_dev_distill.json
  - nmnist_dev_distill.md
  - nmnist_dev_distill_mix.json
  - nmnist_dev_distill_mix.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
  - function: nmnist_dev_variant
    args:
    - nmnist_dev_distill
    - distill
    kwargs:
      base: nmnist_dev_tta
  - function: nmnist_dev_variant
    args:
    - nmnist_dev_distill_mix
    - distill_mix
    kwargs:
      base: nmnist_dev_tta
  answer: See the five-seed comparison below.
- name: nmnist_dev_distill_s34
  title: Distillation, five seeds
  page: nmnist
  question: Over five paired seeds, does either form of distillation help?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_distill_s34 --variants distill distill_mix --checkpoint
    last --seeds 3 4 --jobs 2 --teacher runs/nmnist_ablation/nmnist_dev_r3d_fused/nmnist_r3d_s3/version_0/checkpoints/last.ckpt
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`); the teacher checkpoint the results
    file names'
  results:
  - nmnist_dev_distill.json
  - nmnist_dev_distill.md
  - nmnist_dev_distill_mix.json
  - nmnist_dev_distill_mix.md
  - nmnist_dev_distill_s34.json
  - nmnist_dev_distill_s34.md
  - nmnist_dev_resnet_s34.json
  - nmnist_dev_resnet_s34.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_more_seeds_of
    args:
    - nmnist_dev_distill_s34
    - distill: nmnist_dev_distill
      distill_mix: nmnist_dev_distill_mix
    kwargs:
      recipe_also: *id001
  answer: 'Neither helps: the student keeps the recipe''s accuracy though its teacher scores higher. `distill_from` stays
    an option.'
- name: nmnist_dev_long_all
  title: Longer training on every Train recording
  page: nmnist
  question: Do 100 epochs on every Train recording (`long_all`) together help, over five seeds?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_long_all --variants long_all --checkpoint last --seeds
    0 1 2 3 4 --jobs 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_long_all.json
  - nmnist_dev_long_all.md
  - nmnist_dev_resnet_s34.json
  - nmnist_dev_resnet_s34.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_long_all
    - long_all
    kwargs:
      base: nmnist_dev_tta
      recipe_also: *id001
  answer: 'Yes on the development split: ahead beyond the interval of the paired difference, so `configs/nmnist.yaml`
    now trains that way (its held-out runs are at the top of this page).'
- name: nmnist_gap
  title: Where the validation/test gap comes from
  page: nmnist
  question: Why does the chosen epoch's validation score overstate the held-out test score?
  command: python studies/nmnist_ablation.py --seeds 0 1 2 3 4 --variants recipe lec_paper
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_ablation.json
  - nmnist_ablation.md
  render:
    function: nmnist_gap
  answer: The chosen score is the largest of many noisy estimates on few recordings; the mean of the last epochs, where
    nothing is chosen, overstates less. No recording is in two splits.
- name: nmnist_baseline
  title: A summed-frame CNN baseline
  page: nmnist
  question: What does a reference that is not a VTN (a 3-layer CNN on the whole recording summed into one frame) reach?
  command: python studies/nmnist_baseline.py --split
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_baseline.json
  render:
    function: nmnist_baseline
  answer: The VTN recipes must beat it; the overview on the protocols page puts them side by side.
- name: nmnist_dev_r3d
  title: R3D-18 at the VTN's recipe (development split)
  page: nmnist
  question: At the recipe of `configs/nmnist.yaml` instead of the accuracy-latency budget, is R3D-18 better than the
    VTN where choices are made?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_r3d --variants r3d --checkpoint last --seeds 0 1 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev.json
  - nmnist_dev.md
  - nmnist_dev_r3d.json
  - nmnist_dev_r3d.md
  render:
    function: nmnist_dev_variant
    args:
    - nmnist_dev_r3d
    - r3d
  answer: Not shown with three seeds (the interval contains 0); five seeds follow below.
- name: nmnist_held_r3d
  title: R3D-18 at the VTN's recipe (held-out ids)
  page: nmnist
  question: And on ids 801-1000, run at the same time?
  command:
  - python studies/nmnist_ablation.py --name nmnist_held_r3d --variants r3d --checkpoint last --seeds 0 1 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_final.json
  - nmnist_final.md
  - nmnist_held_r3d.json
  - nmnist_held_r3d.md
  render:
    function: nmnist_held_variant
    args:
    - nmnist_held_r3d
  answer: Its mean reaches the goal set for these ids, but its fits took longer than the budget with two trainings sharing
    the CPU.
- name: nmnist_held_r3d_alone
  title: R3D-18 fitted alone
  page: nmnist
  question: How long does R3D-18's fit take with the CPU to itself?
  command:
  - python studies/nmnist_ablation.py --name nmnist_held_r3d_alone --variants nmnist_r3d --checkpoint last --seeds 0
    1 2 --jobs 1
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_held_r3d.json
  - nmnist_held_r3d.md
  - nmnist_held_r3d_alone.json
  - nmnist_held_r3d_alone.md
  render:
    function: fit_alone
    args:
    - nmnist_held_r3d_alone
    - nmnist_r3d
    - nmnist_held_r3d
    - r3d
  answer: 'Still over the budget (the verdict beside the fit time): the profiler put the rest in AdamW run one tensor
    at a time and in checkpoint writes.'
- name: nmnist_held_r3d_fused
  title: R3D-18 with the fused AdamW
  page: nmnist
  question: With AdamW's fused form and one checkpoint file, does `configs/nmnist_r3d.yaml` fit within the budget and
    reach the goal?
  command:
  - python studies/nmnist_ablation.py --name nmnist_held_r3d_fused --variants nmnist_r3d --checkpoint last --seeds 0
    1 2 --jobs 1
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_held_r3d_alone.json
  - nmnist_held_r3d_alone.md
  - nmnist_held_r3d_fused.json
  - nmnist_held_r3d_fused.md
  render:
    function: fit_alone
    args:
    - nmnist_held_r3d_fused
    - nmnist_r3d
    - nmnist_held_r3d_alone
    - nmnist_r3d
  answer: The verdict beside each fit gives the budget, the test accuracy the goal (the overview applies the rule).
- name: nmnist_dev_r3d_fused
  title: R3D-18 against the VTN, five seeds (development split)
  page: nmnist
  question: Over five paired seeds on the development split, is R3D-18 at this recipe the more accurate model?
  command:
  - python studies/nmnist_ablation.py --dev --name nmnist_dev_r3d_fused --variants nmnist_r3d --checkpoint last --seeds
    3 4 --jobs 2
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; the development split (train ids 1-640, test 641-800: `--dev`)'
  results:
  - nmnist_dev_r3d.json
  - nmnist_dev_r3d.md
  - nmnist_dev_r3d_fused.json
  - nmnist_dev_r3d_fused.md
  - nmnist_dev_resnet_s34.json
  - nmnist_dev_resnet_s34.md
  - nmnist_dev_tta.json
  - nmnist_dev_tta.md
  render:
    function: nmnist_dev_more_seeds
    args:
    - nmnist_dev_r3d_fused
    - nmnist_r3d
    kwargs:
      first: nmnist_dev_r3d
      first_variant: r3d
      recipe_also: *id001
  answer: 'Yes: the interval of the difference lies above 0 (the pooled line). For N-MNIST this project recommends `configs/nmnist.yaml`
    followed by `configs/nmnist_r3d.yaml`; `configs/nmnist.yaml` alone stays the VTN, the fast model.'
- name: nmnist_held_r3d_fused_s34
  title: R3D-18, five seeds on the held-out ids
  page: nmnist
  question: Over five seeds on ids 801-1000, does the recommended recipe meet the goal?
  command:
  - python studies/nmnist_ablation.py --name nmnist_held_r3d_fused_s34 --variants nmnist_r3d --checkpoint last --seeds
    3 4 --jobs 1
  data: 'N-MNIST: 1,000 samples of the published N-MNIST Train set (ids 1-1000 per digit; not shipped, the study reads them from a folder beside the checkout, see `studies/nmnist_ablation.py`); `studies/nmnist_ablation.py`
    lays out the splits; trained on ids 1-800, tested on ids 801-1000'
  results:
  - nmnist_final.json
  - nmnist_final.md
  - nmnist_held_r3d_fused.json
  - nmnist_held_r3d_fused.md
  - nmnist_held_r3d_fused_s34.json
  - nmnist_held_r3d_fused_s34.md
  render:
    function: held_more_seeds
    args:
    - nmnist_held_r3d_fused_s34
    - nmnist_r3d
    kwargs:
      first: nmnist_held_r3d_fused
  answer: It is ahead of the VTN recipe beyond the interval of the difference; whether every fit is within the budget
    is in the fit lines (the overview applies the rule).
- name: tool_times
  title: How long each tool takes
  page: speed
  question: How long does each measuring tool's quick and full mode take on this machine?
  command: python benchmarks/time_tools.py
  data: what each tool needs
  results:
  - tool_times.json
  render:
    function: tool_times
  answer: The quick modes are smoke runs meant to finish within two minutes and the full modes within ten on an idle
    machine; the load column says how much else shared the CPU when each was timed. The tools whose full mode is a training
    study (`ablation`, `accuracy_latency`, `reproduce`) take as long as the study, and `gpu.sh` stops itself within its
    time budget on a GPU.
