//! The channels-last CPU path (`ChannelOrder::Nhwc`, the direct kernels) computes
//! the same network as burn's own `conv2d` and `interpolate`
//! (`ChannelOrder::Nchw`, the path a GPU takes): the same Q values, and with the
//! `train` feature the same gradients for every weight.

use burn::prelude::*;
use dqrm_shared::camera::Resolution;
use dqrm_shared::net::fcn::{self, ChannelOrder};
use dqrm_shared::net::{nhwc, FcnConfig, NetPreset};

fn cpu(channels: usize) -> FcnConfig {
    NetPreset::Cpu.fcn(channels, Resolution::SMALL)
}

fn input(n: usize, c: usize, h: usize, w: usize, device: &Device) -> Tensor<4> {
    let values: Vec<f32> = (0..n * c * h * w).map(|i| ((i * 7919) % 1009) as f32 / 1009.0).collect();
    Tensor::from_data(TensorData::new(values, [n, c, h, w]), device)
}

fn assert_close(got: Vec<f32>, want: Vec<f32>, tol: f32, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!((g - w).abs() <= tol * scale, "{what}[{i}]: {g} vs {w} (scale {scale})");
    }
}

#[test]
fn flex_takes_the_channels_last_path() {
    assert!(nhwc::runs_on(&Device::flex()));
}

#[test]
fn both_layouts_give_the_same_q_values() {
    let device = Device::flex();
    device.seed(3);
    let cases =
        [(6, 1, None, 0), (7, 1, None, 0), (6, 2, None, 0), (7, 4, None, 0), (7, 4, Some(0.1), 0), (7, 4, None, 4)];
    for (channels, stride, leaky, context) in cases {
        let net = cpu(channels).with_stride(stride).with_leaky_relu(leaky).with_context(context).init(&device);
        // Make the zero-initialised output layer non-zero, so Q varies.
        let net = net.map(&mut Shake);
        let x = input(3, channels, 32, 64, &device);
        let nhwc = net.forward_in(x.clone(), ChannelOrder::Nhwc);
        let nchw = net.forward_in(x, ChannelOrder::Nchw);
        assert_eq!(nhwc.dims(), [3, 32, 64]);
        let (a, b) = (vec(nhwc), vec(nchw));
        assert!(b.iter().any(|v| (v - b[0]).abs() > 1e-3), "Q should vary over pixels");
        assert_close(
            a,
            b,
            1e-4,
            &format!("Q, {channels} channels, stride {stride}, leaky {leaky:?}, context {context}"),
        );
    }
}

/// At stride 4 the heatmap still has a value of its own at every pixel:
/// the 16 pixels of one patch differ, in both layouts alike.
#[test]
fn a_strided_network_keeps_every_pixel_of_its_heatmap() {
    let device = Device::flex();
    device.seed(4);
    let net = cpu(6).with_stride(4).init(&device).map(&mut Shake);
    let q = vec(net.forward_in(input(1, 6, 32, 64, &device), ChannelOrder::Nhwc));
    let patch: Vec<f32> = (0..4).flat_map(|y| (0..4).map(move |x| (y, x))).map(|(y, x)| q[y * 64 + x]).collect();
    let distinct = patch.iter().filter(|v| (*v - patch[0]).abs() > 1e-6).count();
    assert!(distinct >= 12, "the 16 values of a patch should differ: {patch:?}");
}

#[cfg(feature = "train")]
#[test]
fn both_layouts_give_the_same_gradients() {
    let device = Device::flex().autodiff();
    assert!(nhwc::runs_on(&device));
    device.seed(5);
    let x = input(2, 6, 32, 64, &device);
    let weights = input(1, 1, 32, 64, &device).reshape([1, 32, 64]);
    for (stride, leaky, context) in [(1, None, 0), (4, None, 0), (4, Some(0.1), 0), (4, None, 3)] {
        let net = cpu(6).with_stride(stride).with_leaky_relu(leaky).with_context(context);
        let net = net.init(&device).map(&mut Shake).map(&mut Leaves);
        let (a, b) = (grads(&net, &x, &weights, ChannelOrder::Nhwc), grads(&net, &x, &weights, ChannelOrder::Nchw));
        assert_eq!(a.len(), b.len());
        if context > 0 {
            // The eight bias maps, visited last, are trained: each gets a
            // gradient that is not zero.
            let plain = cpu(6).with_stride(stride).with_leaky_relu(leaky).init(&device);
            let n = grads(&plain.map(&mut Leaves), &x, &weights, ChannelOrder::Nhwc).len();
            assert_eq!(a.len(), n + 8);
            assert!(a[n..].iter().all(|g| g.iter().any(|&v| v != 0.0)), "bias maps with a zero gradient");
        }
        for (i, (ga, gb)) in a.into_iter().zip(b).enumerate() {
            assert_close(ga, gb, 1e-3, &format!("stride {stride}, leaky {leaky:?}, context {context}, parameter {i}"));
        }
    }
}

/// Every parameter's gradient of `sum(Q · weights)`, in visiting order.
#[cfg(feature = "train")]
fn grads(net: &fcn::Fcn, x: &Tensor<4>, weights: &Tensor<3>, layout: ChannelOrder) -> Vec<Vec<f32>> {
    use burn::module::{ModuleVisitor, Param};

    /// Every parameter's gradient, in visiting order.
    struct Grads<'a>(&'a burn::tensor::Gradients, Vec<Vec<f32>>);
    impl ModuleVisitor for Grads<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let g = param.val().grad(self.0).expect("every parameter gets a gradient");
            self.1.push(vec(g));
        }
    }
    let loss = (net.forward_in(x.clone(), layout) * weights.clone()).sum();
    let grads = loss.backward();
    let mut visitor = Grads(&grads, vec![]);
    net.visit(&mut visitor);
    visitor.1
}

/// Makes every parameter a leaf that collects its gradient again (the
/// ripple made them sums).
#[cfg(feature = "train")]
struct Leaves;

#[cfg(feature = "train")]
impl burn::module::ModuleMapper for Leaves {
    fn map_float<const D: usize>(&mut self, param: burn::module::Param<Tensor<D>>) -> burn::module::Param<Tensor<D>> {
        param.map(|t| t.detach().require_grad())
    }
}

fn vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32 values")
}

/// Adds a fixed ripple to every parameter (zeros included).
struct Shake;

impl burn::module::ModuleMapper for Shake {
    fn map_float<const D: usize>(&mut self, param: burn::module::Param<Tensor<D>>) -> burn::module::Param<Tensor<D>> {
        param.map(|t| {
            let shape = t.dims();
            let n: usize = shape.iter().product();
            let ripple: Vec<f32> = (0..n).map(|i| ((i * 31) % 17) as f32 / 170.0 - 0.05).collect();
            let ripple = Tensor::<1>::from_data(TensorData::new(ripple, [n]), &t.device()).reshape(shape);
            t + ripple
        })
    }
}

/// burn's own bilinear `interpolate`, the function [`fcn::upsample2`]
/// replaces on the channels-first path.
fn burn_bilinear2(x: Tensor<4>) -> Tensor<4> {
    use burn::tensor::module::interpolate;
    use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
    let [_, _, h, w] = x.dims();
    let options =
        InterpolateOptions::new(InterpolateMode::Bilinear).with_align_corners(false).with_output_size([2 * h, 2 * w]);
    interpolate(x, options)
}

#[test]
fn the_sliced_upsampling_is_burns_bilinear_interpolation() {
    let device = Device::flex();
    for (h, w) in [(4, 8), (1, 3), (5, 1), (20, 40)] {
        let x = input(2, 3, h, w, &device);
        let got = vec(fcn::upsample2(x.clone()));
        assert_close(got, vec(burn_bilinear2(x)), 1e-6, &format!("{h}×{w}"));
    }
}

#[cfg(feature = "train")]
#[test]
fn the_sliced_upsampling_has_burns_bilinear_gradient() {
    let device = Device::flex().autodiff();
    let x = input(2, 3, 5, 8, &device).require_grad();
    let weights = input(2, 3, 10, 16, &device).detach();
    let grad_of = |f: fn(Tensor<4>) -> Tensor<4>| {
        let grads = (f(x.clone()) * weights.clone()).sum().backward();
        vec(x.grad(&grads).expect("x requires grad"))
    };
    assert_close(grad_of(fcn::upsample2), grad_of(burn_bilinear2), 1e-6, "dL/dx");
}
